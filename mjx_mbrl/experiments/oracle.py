"""Oracle check: MPC planning through the true MJX simulator (no learned model) on the forward
task. If the oracle cannot track the speed profile, the robot, TG or reward is the limit; if it
can and the learned model cannot, the model is.

    python -m mjx_mbrl.experiments.oracle [--seeds 2] [--population 100] [--iterations 3] [--horizon 40]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import numpy as np

from mjx_mbrl.plan import controllers
from mjx_mbrl.learn import loop
from mjx_mbrl.core.config import CEMConfig, Config, MPCConfig
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.core.metrics import episode_metrics


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--population", type=int, default=100)
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--horizon", type=int, default=40)
    p.add_argument("--mode", default="async")
    p.add_argument("--out", default=None, help="optional .npz for the episodes")
    args = p.parse_args(argv)
    cfg = Config.paper().replace(
        cem=CEMConfig(iterations=args.iterations, population=args.population, elites=max(4, args.population // 10),
                      horizon=args.horizon),
        mpc=MPCConfig(mode=args.mode)).validate()
    robot = Robot(cfg.robot, cfg.tg)
    ctrl = controllers.oracle_controller(cfg, robot)
    t0 = time.perf_counter()
    eps, _ = jax.jit(jax.vmap(lambda k: loop.mpc_episode(robot, cfg, ctrl, k, loop.knobs(cfg))))(
        jax.random.split(jax.random.PRNGKey(0), args.seeds))
    jax.block_until_ready(eps)
    wall = time.perf_counter() - t0
    m = jax.tree.map(np.asarray, jax.vmap(lambda e: episode_metrics(cfg, e))(eps))
    summary = {"wall_s_incl_compile": round(wall, 1), "cem": [args.iterations, args.population, args.horizon],
               **{k: np.round(v.astype(float), 4).tolist() for k, v in m.items()}}
    if args.out:
        np.savez_compressed(args.out, obs=np.asarray(eps.obs), actions=np.asarray(eps.actions),
                            qpos=np.asarray(eps.qpos))
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
