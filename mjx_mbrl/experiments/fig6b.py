"""Paper Fig. 6b: open-loop velocity prediction of models trained with n = 1, 5, 20.

Collects exploration episodes (smooth random residuals and phase rates around the TG) in MJX,
trains one model per n on the same data and key, and predicts unseen episodes open loop from 4
true observations and the recorded actions.

    python -m mjx_mbrl.experiments.fig6b --out runs/fig6b [--episodes 12] [--horizon 150]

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
from mjx_mbrl.model import network, training
from mjx_mbrl.learn import loop
from mjx_mbrl.io import plots
from mjx_mbrl.io import results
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
        model = network.Dynamics.from_config(network.MinitaurSpec.from_config(cfg), mcfg)
        state = training.init_train_state(model, mcfg, jax.random.fold_in(key, 1))
        t0 = time.perf_counter()
        state, metrics = jax.jit(lambda s, b, k: training.train(model, mcfg, s, b, k, training.Phase(mcfg.multi_step)))(state, buf, jax.random.fold_in(key, 2))
        pred = jax.vmap(lambda h, a: network.open_loop(model, state.best, h, a))(hist0, acts)
        err = np.asarray(jax.vmap(lambda p, t: network.open_loop_error(model, p, t))(pred, true)).mean(0)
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
    results.write_text(args.out / "summary.json", json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())


# --- the claim: open-loop error of a learning sweep's models (the sweep writes it per n) ----------
from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, load  # noqa: E402

SHARE = 0.1  # the largest n's error at least this much below n = 1's for "holds in kind"


def claim_summarize(folder: Path) -> dict:
    f = load(Path(folder) / "sweep" / "summary.json")["fig6b"]
    return {"mae": {n: f[n]["mae_mean"] for n in f}, "std": {n: f[n]["mae_std"] for n in f}}


def claim_status(v: dict) -> str:
    big = max(v["mae"], key=int)
    one, many = v["mae"]["1"], v["mae"][big]
    if one - many > v["std"][big]:
        return HOLDS
    return IN_KIND if one - many > SHARE * one else NOT_REPRODUCED


def _runs(preset: str, n: str):
    return (Run("sweep", "sweep", ("--kind", "learning", "--preset", preset, "--grid", f"n={n}")),)


CLAIM = Claim(
    name="fig6b", title="Multi-step loss, open-loop prediction (Fig. 6b)",
    paper="Fig. 6b: over long open-loop predictions the multi-step loss (n = 20) drifts much less than the single-step loss",
    criterion="150-step open-loop forward-velocity error of the largest n below n = 1's by more than its std over "
              f"seeds (holds), by more than {SHARE:.0%} (holds in kind)",
    runs={"smoke": _runs("smoke", "1,2"), "laptop": _runs("laptop", "1,5,10"), "paper": _runs("paper", "1,5,20")},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=claim_status,
    ours=lambda v: " / ".join(f"n = {n}: {v['mae'][n]:.3f}" for n in sorted(v["mae"], key=int)) + " m/s",
    summarize=claim_summarize, figure=lambda f: Path(f) / "sweep" / "fig6b_open_loop.png")
