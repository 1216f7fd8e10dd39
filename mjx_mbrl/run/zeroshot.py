"""Zero-shot reuse (paper Sec. 5.3): plan for a task the model was never trained on, through a
trained `train` run's models, or run a `baseline` policy on it for comparison."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.model import network
from mjx_mbrl.learn import loop
from mjx_mbrl.io import plots, results
from mjx_mbrl.run import host, runner
from mjx_mbrl.core import devices, streams, tasks
from mjx_mbrl.io.render import render_or_warn
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.core.metrics import episode_metrics_fn


def model_source(path, task: str, seeds: int, keys, overrides=()):
    """A `train` run's models planning for `task`: (config, episodes () -> Episodes (seeds, E),
    mj_model, what, training seeds). Evaluation seed k uses training seed k mod N's model."""
    _, rs, meta = runner.load_run(path)
    cfg = runner.trained_config(path, list(overrides) + [f"task.name={task}"])
    n_train = meta.runs
    robot, model = Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames, keys.shape[0] * keys.shape[1]), network.build(cfg)
    params = jax.tree.map(lambda x: x[jnp.arange(seeds) % n_train], rs.train.best)
    knobs = loop.knobs(cfg)
    episodes_fn = lambda: jax.jit(jax.vmap(lambda p, k: loop.model_episodes(robot, model, cfg, p, k, knobs)[0]))(
        params, keys)
    what = f"the trained model of checkpoint step {meta.done}/{len(meta.steps)}"
    return cfg, episodes_fn, robot.mj_model, what, n_train


def zero_shot(path, task: str, episodes: int, seeds: int, out: Path, video: bool = True, seed0: int = 0,
              overrides: list[str] = (), source=model_source) -> dict:
    """Plan for a new task through a trained model: no data is added and nothing is trained.
    `source` (path, task, seeds, keys (seeds, E, 2), overrides) -> (config, episodes function,
    mj_model, what, training seeds) says what acts: the trained models (`model_source`), or a
    `baseline` policy (`baselines.brax_train.policy_source`: a policy cannot be re-targeted, it
    shows what a model-free learner carries over)."""
    spec = tasks.get(task)  # an unknown task: refused before the folder is touched
    out = Path(out)
    with host.claim(out, "zero-shot", resumable=False):  # before any work: the folder is this run's
        base = streams.stream(seed0, streams.ZERO_SHOT)
        keys = jax.vmap(lambda s: jax.vmap(lambda e: jax.random.fold_in(jax.random.fold_in(base, s), e))(
            jnp.arange(episodes)))(jnp.arange(seeds))
        cfg, episodes_fn, mj_model, what, n_train = source(path, task, seeds, keys, overrides)
        devices.check_fits(devices.run_bytes(cfg, seeds, episodes))  # before the episodes compile
        print(f"zero-shot {task!r}: {seeds} seed(s) x {episodes} episode(s) through {what} "
              f"(compiling first)...", file=sys.stderr)
        t0 = time.perf_counter()
        eps = jax.block_until_ready(episodes_fn())
        wall = time.perf_counter() - t0
        rows = results.episode_rows(episode_metrics_fn(cfg)(eps), eps.length, 0, np.zeros(seeds, int), "zero-shot")
        for r in rows:
            r["task"] = task
            r["model_seed"] = r["seed"] % n_train
        results.write_jsonl(out / "metrics.jsonl", rows)
        results.save_rollout(out, eps, 0, cfg.robot)
        obs0 = np.asarray(eps.true_obs[0, 0])
        plots.plot_speed_tracking(out / "speed_tracking.png", cfg, obs0, title=f"{task}: speed, seed 0 episode 0")
        plots.plot_xy(out / "xy.png", np.asarray(eps.qpos[:, 0, :, :2]), np.asarray(eps.length[:, 0]),
                      title=f"{task}: base trajectory, episode 0 of each seed")
        files = ["metrics.jsonl", "summary.json", "rollout_latest.npz", "speed_tracking.png", "xy.png"]
        if video and render_or_warn(out / "zero_shot.mp4", mj_model, np.asarray(eps.qpos[0, 0]),
                                    cfg.robot.control_dt):
            files.append("zero_shot.mp4")
        keys_ = ("return", "mean_speed_const", "tracking_error", "mean_yaw_rate_const")
        summary = {"task": task, "source": what, "seeds": seeds, "episodes": episodes, "wall_s": round(wall, 1),
                   "falls": sum(r["fell"] for r in rows),
                   **{k: round(float(np.mean([r[k] for r in rows])), 4) for k in keys_},
                   "desired_speed_const": round(float(spec.speed(jnp.float32(cfg.task.episode_time), cfg.task)), 4),
                   "files": files}
        if spec.yaw_rate is not None:
            summary["desired_yaw_rate"] = float(spec.yaw_rate(jnp.float32(0.0), cfg.task))
        results.write_json(out / "summary.json", summary)
    return summary
