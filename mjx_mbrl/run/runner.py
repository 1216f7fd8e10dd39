"""Host side of the learning loop: runs the pure phases of loop.py for K seeds (vmapped), with a
progress bar, an orbax checkpoint after every phase, metrics.jsonl, plots and a video.

A killed run resumes (`resume=True`) from the last complete checkpoint; because every phase is a
deterministic function of the checkpointed state, the resumed run's metrics equal those of an
uninterrupted one.
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.io import checkpoint, results
from mjx_mbrl.run import host
from mjx_mbrl.core import devices, streams
from mjx_mbrl.model import network
from mjx_mbrl.learn import loop
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.core.devices import Batch
from mjx_mbrl.io.render import render_or_warn
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.core.metrics import episode_metrics_fn
from mjx_mbrl.io import plots


def _named(name: str, fn):
    """fn under `name` (what compile logs and profiles call its program)."""
    fn.__name__ = fn.__qualname__ = name
    return fn


class Runner:
    """The learning loop's phases, jitted and vmapped over a batch of RunStates (seeds, or a sweep's
    settings x seeds), sharded over the local devices (see Batch)."""

    def __init__(self, cfg: Config, size: int):
        self.cfg, self.size = cfg, size
        worlds = size * max(cfg.explore.episodes, cfg.loop.episodes_per_round)  # robots a phase steps at once
        self.robot = Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames, worlds)
        self.model = network.build(cfg)
        self.batch = Batch(size)
        r, m = self.robot, self.model
        self.explore = self.batch.jit(_named("explore_phase", lambda rs: loop.explore_phase(r, cfg, rs)))
        self.train = self.batch.jit(_named("train_phase", lambda rs: loop.train_phase(m, cfg, rs)))
        self.collect = self.batch.jit(_named("collect_phase", lambda rs: loop.collect_phase(r, m, cfg, rs)[:2]))
        self.metrics = episode_metrics_fn(cfg)

    @staticmethod
    @functools.lru_cache(maxsize=4)
    def cached(cfg: Config, size: int) -> "Runner":
        """One Runner (and so one set of compiled phases) per (config, batch size) in a process:
        a resumed or repeated run in the same process compiles nothing again."""
        return Runner(cfg, size)

    def compile_ahead(self, rs) -> None:
        """Compile the train and collect phases in background threads now (rs: a batch of
        RunStates of the shapes they will get), so that their compiles overlap exploration."""
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(2, thread_name_prefix="compile")
        for phase in (self.train, self.collect):
            if phase.ahead is None:
                phase.compile_ahead(pool, rs)
        pool.shutdown(wait=False)

    def init(self, keys, knobs: loop.Knobs):
        """RunStates for a batch of keys (size,) and knobs (size, ...)."""
        return jax.jit(jax.vmap(_named("init_runs", lambda k, n: loop.init_run(self.cfg, self.model, k, n))))(keys, knobs)

    def template(self):
        keys = jax.ShapeDtypeStruct((self.size, 2), jnp.uint32)
        knobs = jax.tree.map(lambda x: jax.ShapeDtypeStruct((self.size,) + x.shape, x.dtype), loop.knobs(self.cfg))
        return jax.eval_shape(self.init, keys, knobs)


def seed_keys(seed0: int, seeds: int):
    """Run keys of seeds 0..seeds-1: the same for every setting of a sweep (common random numbers)."""
    return streams.run_keys(seed0, seeds)


def seed_knobs(cfg: Config, seeds: int) -> loop.Knobs:
    """The config's knobs for a batch of `seeds` runs of one setting: (seeds, ...)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (seeds,) + x.shape), loop.knobs(cfg))


class LearnJob(host.Job):
    """The learning loop's phases (loop.phases) for a batch of runs: keys (B,), knobs (B, ...);
    labels[b] names run b in the metrics rows."""

    kind = "model"
    sliced = loop.EPISODE_ARRAYS

    def __init__(self, cfg: Config, keys, knobs: loop.Knobs, labels: list[dict], desc: str = "",
                 compile_ahead: bool = True):
        loop.needs_prior(cfg)
        self.cfg, self.knobs, self.labels, self.desc, self.compile_ahead = cfg, knobs, labels, desc, compile_ahead
        self.keys = keys
        self.steps = loop.phases(cfg)
        self.ident = {"keys": np.asarray(keys).tolist()}  # the runs' keys: another --seed gives other keys
        self.runner = Runner.cached(cfg, len(labels))
        self.batch_layout = self.runner.batch.meta()["batch"]
        self.figures = False  # at the end: learning curve, Fig. 4b/4c plots and the video (train)

    def init(self):
        return self.runner.init(self.keys, self.knobs)

    def template(self, done, meta):
        return self.runner.template()

    def stored(self, rs):
        return self.runner.batch.stored(rs)

    def prepare(self, rs, opts: host.Options) -> None:
        self.out = Path(opts.out)  # where the steps' rollout archives go
        if self.compile_ahead:  # the train and collect phases compile while exploration runs
            self.runner.compile_ahead(rs)

    def describe(self, i, rs) -> str:
        return f"{self.desc}{self.steps[i]:>7} (episodes {int(rs.episodes[0])}/{self.cfg.loop.total_episodes})"

    def step(self, i, rs, emit):
        kind, runner = self.steps[i], self.runner
        if kind == "train":
            rs, tm = runner.train(rs)
            return rs, [], "best_val_loss=" + str([round(float(v), 4) for v in np.asarray(tm["best_val_loss"])])
        first = int(rs.episodes[0])
        rs, eps = (runner.explore(rs) if kind == "explore" else runner.collect(rs))
        before = np.asarray(rs.env_steps) - np.asarray(eps.length).sum(1)
        new_rows = results.episode_rows(runner.metrics(eps), eps.length, first, before, kind, self.labels)
        newest = [r for r in new_rows if r["episode"] == new_rows[-1]["episode"]]
        note = (f"returns={[r['return'] for r in newest]} "
                f"speed(m/s)={[round(r['mean_speed_const'], 2) for r in newest]}")
        return host.StepResult(rs, new_rows, note, (functools.partial(results.save_rollout, self.out, eps, first, self.cfg.robot),))


    def finish(self, res: host.Result, opts: host.Options) -> None:
        if self.figures and devices.is_primary():
            _results(self.cfg, self.runner, Path(opts.out), res.rows, opts.video)


def run(cfg: Config, seeds: int, opts: host.Options) -> list[dict]:
    """The whole learning run for `seeds` seeds; returns the metrics rows (also in metrics.jsonl)."""
    job = LearnJob(cfg, seed_keys(opts.seed, seeds), seed_knobs(cfg, seeds), [{"seed": s} for s in range(seeds)])
    job.figures = True
    return learn(job, opts).rows


def learn(job: LearnJob, opts: host.Options) -> host.Result:
    """Every phase of the learning loop for the job's runs, through the host loop."""
    return host.run(job, opts)


def _results(cfg: Config, runner: Runner, out: Path, rows: list[dict], video: bool) -> None:
    plots.plot_learning_curve(out / "learning_curve.png", rows)
    data = np.load(out / "rollout_latest.npz")
    obs, qpos = data["true_obs"][0, -1], data["qpos"][0, -1]
    plots.plot_speed_tracking(out / "speed_tracking.png", cfg, obs)
    plots.plot_gait(out / "gait.png", cfg, obs)
    if video:
        render_or_warn(out / "last_episode.mp4", runner.robot.mj_model, qpos, cfg.robot.control_dt)


# -- loading a trained run -------------------------------------------------------------------------------


def _refuse_unless_model(ckpt: Path, meta) -> None:
    """Refuses a policy checkpoint or one without a seed count."""
    if meta is not None and meta.kind == "policy":
        raise checkpoint.CheckpointError(
            f"{ckpt} is a policy checkpoint (mjx-mbrl baseline --algo {meta.ident['algo']}), not a model "
            f"checkpoint (mjx-mbrl train)")
    if meta is None or meta.kind != "model" or not meta.runs:
        raise checkpoint.CheckpointError(f"{ckpt} is not a `mjx-mbrl train` checkpoint (no seed count)")


def load_run(path):
    """(config, RunState of all training seeds, meta) from a `train` checkpoint alone: its newest
    intact step (a damaged newer one is skipped with one line on stderr)."""
    ckpt = checkpoint.checkpoint_dir(path)

    def template_for(step, cfg, meta):
        _refuse_unless_model(ckpt, meta)
        return Runner(cfg, meta.runs).template()

    _, cfg, meta, rs = checkpoint.load(ckpt, template_for)
    return cfg, rs, meta


def trained_config(path, overrides=()) -> Config:
    """A `train` checkpoint's config with `overrides` ("section.field=value") applied, validated;
    the model's shape must stay as trained."""
    ckpt = checkpoint.checkpoint_dir(path)
    _, trained, meta = checkpoint.load_meta(ckpt)
    _refuse_unless_model(ckpt, meta)
    cfg = trained.override(list(overrides)).validate()
    if network.build(cfg) != network.build(trained):
        raise ConfigError("--set: the model's shape must stay as trained (model.* and robot.history are fixed)")
    return cfg
