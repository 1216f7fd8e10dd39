"""Host side of the learning loop: runs the pure phases of loop.py for K seeds (vmapped), with a
progress bar, an orbax checkpoint after every phase, metrics.jsonl, plots and a video.

A killed run resumes (`resume=True`) from the last complete checkpoint; because every phase is a
deterministic function of the checkpointed state, the resumed run's metrics equal those of an
uninterrupted one.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl import checkpoint, dynamics, loop
from mjx_mbrl.config import Config
from mjx_mbrl.robot import Robot

STOP_AFTER_ENV = "MJX_MBRL_STOP_AFTER_PHASE"  # tests: exit abruptly after this many phases


class Runner:
    def __init__(self, cfg: Config, seeds: int):
        self.cfg, self.seeds = cfg, seeds
        self.robot = Robot(cfg.robot, cfg.tg)
        self.model = dynamics.build(cfg)
        r, m = self.robot, self.model
        self.explore = jax.jit(jax.vmap(lambda rs: loop.explore_phase(r, cfg, rs)))
        self.train = jax.jit(jax.vmap(lambda rs: loop.train_phase(m, cfg, rs)))
        self.collect = jax.jit(jax.vmap(lambda rs: loop.collect_phase(r, m, cfg, rs)[:2]))
        self.metrics = jax.jit(jax.vmap(jax.vmap(lambda ep: loop.episode_metrics(cfg, ep))))

    def init(self, seed0: int = 0):
        keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.PRNGKey(seed0), s))(jnp.arange(self.seeds))
        return jax.vmap(lambda k: loop.init_run(self.cfg, self.model, k))(keys)

    def template(self):
        return jax.eval_shape(self.init)


def run(cfg: Config, seeds: int, out: Path, resume: bool = False, progress: bool = True, video: bool = True,
        seed0: int = 0) -> list[dict]:
    """The whole learning run for `seeds` seeds; returns the metrics rows (also in metrics.jsonl)."""
    out = Path(out)
    ckpt_dir = out / "checkpoints"
    plan = loop.phases(cfg)
    runner = Runner(cfg, seeds)
    rows: list[dict] = []
    start = 0
    if resume and checkpoint.latest_step(ckpt_dir) is not None:
        step, saved_cfg, meta = checkpoint.load_meta(ckpt_dir)
        if saved_cfg.to_dict() != cfg.to_dict() or meta.get("seeds") != seeds:
            raise checkpoint.CheckpointError(
                f"{ckpt_dir} was written by another config or seed count; rerun without --resume or "
                f"with the same --preset and --seeds")
        rs = checkpoint.restore(ckpt_dir, runner.template(), step, cfg)
        rows, start = meta["rows"], meta["next_phase"]
        print(f"resuming after phase {start}/{len(plan)} ({plan[start - 1]})", file=sys.stderr)
    elif ckpt_dir.exists() and checkpoint.latest_step(ckpt_dir) is not None:
        raise checkpoint.CheckpointError(f"{ckpt_dir} already holds a run: pass --resume to continue it, "
                                         f"or choose another --out")
    else:
        rs = runner.init(seed0)
    out.mkdir(parents=True, exist_ok=True)
    bar = _bar(len(plan), start, progress)
    last_eps = None
    stop_after = int(os.environ.get(STOP_AFTER_ENV, "0"))
    for i in range(start, len(plan)):
        kind = plan[i]
        bar.set_description(f"{kind:>7} (episodes {int(rs.episodes[0])}/{cfg.loop.total_episodes})")
        t0 = time.perf_counter()
        if kind == "train":
            rs, tm = runner.train(rs)
            info = {"best_val_loss": [round(float(v), 4) for v in np.asarray(tm["best_val_loss"])]}
        else:
            first = int(rs.episodes[0])
            rs, eps = (runner.explore(rs) if kind == "explore" else runner.collect(rs))
            new_rows = _rows(runner, eps, first, rs, kind)
            rows += new_rows
            last_eps = eps
            info = {"returns": [r["return"] for r in new_rows if r["episode"] == new_rows[-1]["episode"]]}
            _save_rollout(out, eps, first)
        jax.block_until_ready(rs)
        checkpoint.save(ckpt_dir, i + 1, rs, cfg, {"next_phase": i + 1, "rows": rows, "seeds": seeds,
                                                  "phases": plan})
        _write_metrics(out, rows)
        bar.set_postfix_str(f"{time.perf_counter() - t0:.0f}s " + " ".join(
            f"{k}={v}" for k, v in info.items()))
        bar.update(1)
        if stop_after and i + 1 >= stop_after:
            bar.close()
            os._exit(3)  # simulate a kill right after a checkpoint
    bar.close()
    _results(cfg, runner, out, rows, video)
    return rows


def _bar(total, start, enabled):
    from tqdm import tqdm

    return tqdm(total=total, initial=start, disable=not enabled, unit="phase", file=sys.stderr,
                dynamic_ncols=True)


def _rows(runner: Runner, eps, first: int, rs, kind: str) -> list[dict]:
    m = jax.tree.map(np.asarray, runner.metrics(eps))
    n = m["return"].shape[1]
    lengths = np.asarray(eps.length)
    rows = []
    for s in range(runner.seeds):
        steps_before = int(np.asarray(rs.env_steps)[s]) - int(lengths[s].sum())
        for j in range(n):
            steps_before += int(lengths[s, j])
            rows.append({
                "seed": s, "episode": first + j, "kind": kind, "env_steps": steps_before,
                "return": round(float(m["return"][s, j]), 5), "mean_speed": round(float(m["mean_speed"][s, j]), 5),
                "mean_speed_const": round(float(m["mean_speed_const"][s, j]), 5),
                "tracking_error": round(float(m["tracking_error"][s, j]), 5), "fell": bool(m["fell"][s, j]),
                "length": int(m["length"][s, j])})
    return rows


def _save_rollout(out: Path, eps, first: int) -> None:
    """The latest phase's episodes, all seeds: what plots, videos and `render` read."""
    np.savez_compressed(out / "rollout_latest.npz", obs=np.asarray(eps.obs), actions=np.asarray(eps.actions),
                        qpos=np.asarray(eps.qpos), length=np.asarray(eps.length), first_episode=first)


def _write_metrics(out: Path, rows: list[dict]) -> None:
    tmp = out / "metrics.jsonl.tmp"
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
    tmp.replace(out / "metrics.jsonl")


def _results(cfg: Config, runner: Runner, out: Path, rows: list[dict], video: bool) -> None:
    from mjx_mbrl import plots

    plots.plot_learning_curve(out / "learning_curve.png", rows)
    data = np.load(out / "rollout_latest.npz")
    obs, qpos, actions = data["obs"][0, -1], data["qpos"][0, -1], data["actions"][0, -1]
    plots.plot_speed_tracking(out / "speed_tracking.png", cfg, obs)
    plots.plot_gait(out / "gait.png", cfg, obs, actions)
    if video:
        from mjx_mbrl.render import RenderError, render_rollout

        try:
            render_rollout(out / "last_episode.mp4", runner.robot.mj_model, qpos, cfg.robot.control_dt)
        except RenderError as e:
            print(f"mjx-mbrl: {e}", file=sys.stderr)
