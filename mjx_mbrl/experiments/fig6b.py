"""Paper Fig. 6b: open-loop velocity prediction of models trained with n = 1, 5, 20.

Collects exploration episodes (smooth random residuals and phase rates around the TG) in MJX,
trains one model per n on the same data and key, and predicts unseen episodes open loop from 4
true observations and the recorded actions.

    python experiments/fig6b_multistep.py --out runs/fig6b [--episodes 12] [--horizon 150]

Writes fig6b.png (forward velocity on one unseen stretch), errors.csv (per-step mean absolute
error of every physical state component for each n, averaged over --starts stretches of
--test-episodes unseen episodes) and summary.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.model import buffer as B
from mjx_mbrl.model import dynamics as D
from mjx_mbrl.learn import loop
from mjx_mbrl.io import plots
from mjx_mbrl.cli.main import enable_compilation_cache
from mjx_mbrl.core.config import Config, ModelConfig
from mjx_mbrl.sim.robot import Robot

COMPONENTS = ["vx", "vy", "vz", "roll", "pitch", "yaw"] + [f"motor{i}" for i in range(8)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("runs/fig6b"))
    p.add_argument("--episodes", type=int, default=12, help="training episodes (default 12)")
    p.add_argument("--horizon", type=int, default=150, help="open-loop prediction steps (default 150)")
    p.add_argument("--steps", type=int, nargs=3, default=[1, 5, 20], metavar="N", help="n values")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--test-episodes", type=int, default=3)
    p.add_argument("--starts", type=int, default=8, help="prediction start points per test episode")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    enable_compilation_cache()
    cfg = Config.paper()
    robot = Robot(cfg.robot, cfg.tg)
    args.out.mkdir(parents=True, exist_ok=True)
    key = jax.random.PRNGKey(args.seed)
    t0 = time.perf_counter()
    episodes = jax.jit(jax.vmap(lambda k: loop.explore_episode(robot, cfg, k, loop.knobs(cfg))))(
        jax.random.split(key, args.episodes + args.test_episodes))
    print(f"collected {args.episodes + args.test_episodes} episodes in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    buf = B.empty(args.episodes, cfg.episode_steps, 18, 12)
    for e in range(args.episodes):
        buf = B.add_episode(buf, episodes.obs[e], episodes.actions[e], episodes.length[e])
    # unseen stretches after the start-up transient
    starts = np.linspace(100, cfg.episode_steps - args.horizon - 1, args.starts).astype(int)
    cases = [(e, s) for e in range(args.episodes, args.episodes + args.test_episodes) for s in starts]
    hist0 = jnp.stack([episodes.obs[e, s - 3:s + 1] for e, s in cases])
    true = jnp.stack([episodes.obs[e, s + 1:s + 1 + args.horizon] for e, s in cases])
    acts = jnp.stack([episodes.actions[e, s:s + args.horizon] for e, s in cases])
    preds, errors, summary = {}, {}, {}
    for n in args.steps:
        mcfg = ModelConfig(multi_step=n, epochs=args.epochs)
        model = D.Dynamics.from_config(D.MinitaurSpec.from_config(cfg), mcfg)
        state = D.init_train_state(model, mcfg, jax.random.fold_in(key, 1))
        t0 = time.perf_counter()
        state, metrics = jax.jit(lambda s, b, k: D.train(model, mcfg, s, b, k, mcfg.multi_step))(state, buf, jax.random.fold_in(key, 2))
        pred = jax.vmap(lambda h, a: D.open_loop(model, state.best, h, a))(hist0, acts)
        err = np.asarray(jax.vmap(lambda p, t: D.open_loop_error(model, p, t))(pred, true)).mean(0)
        preds[f"n = {n}"] = np.asarray(pred[0, :, 0])
        errors[n] = err
        summary[n] = {"train_s": round(time.perf_counter() - t0, 1),
                      "best_val_loss": float(metrics["best_val_loss"]),
                      "vx_mae": float(err[:, 0].mean()), "vx_mae_last_50": float(err[-50:, 0].mean()),
                      "mae_all_components": float(err.mean())}
        print(f"n={n}: {summary[n]}", file=sys.stderr)
    t = cfg.robot.control_dt * np.arange(1, args.horizon + 1)
    plots.plot_open_loop(args.out / "fig6b.png", t, np.asarray(true[0, :, 0]), preds)
    with open(args.out / "errors.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["n", "step"] + COMPONENTS)
        for n, err in errors.items():
            for k, row in enumerate(err):
                w.writerow([n, k + 1] + [f"{v:.6g}" for v in row])
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
