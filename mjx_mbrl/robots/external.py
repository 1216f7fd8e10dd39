"""Learning on an external robot: the paper's protocol with the robot outside the JAX
graph, stepped from Python through gymnasium's interface (hostenv.py): PyBullet's Minitaur, or a
real one. The pure pieces are the in-graph learner's own: loop.exploration_actions, loop's buffer
update and train_phase, episode_metrics, the episode definitions (loop.explore_start,
loop.mpc_keys) and their assembly (loop.assemble_episode); MPC episodes run through
realtime.run_virtual (exact latency) with the same planner. One run (one seed); a checkpoint after every phase.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.io import results
from mjx_mbrl.model import buffer as B, network
from mjx_mbrl.learn import loop
from mjx_mbrl.robots import realtime
from mjx_mbrl.run import host, runner
from mjx_mbrl.core import streams
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.core.metrics import episode_metrics


def _frames(obs, true_obs, done=False) -> loop.Frame:
    """A host robot's frames (..., 18): no joint positions or motor commands kept."""
    lead = np.shape(obs)[:-1]
    return loop.Frame(obs=np.asarray(obs, np.float32), true_obs=np.asarray(true_obs, np.float32),
                      qpos=np.zeros(lead + (1,), np.float32), done=np.broadcast_to(np.asarray(done), lead),
                      command=np.zeros(lead + (8,), np.float32))


def episode_from_log(cfg: Config, first, actions, obs, true_obs, fell: bool) -> loop.Episode:
    """A host episode (first: the reset's (obs, true_obs); per step the action and the observations
    after it, n <= T steps) through loop.assemble_episode: the steps after a fall repeat the last."""
    T, n = cfg.episode_steps, len(actions)
    pad = lambda rows: np.concatenate([rows, np.repeat(rows[-1:], T - n, 0)])
    done = np.arange(T) >= n - 1 if fell else np.zeros(T, bool)
    steps = _frames(pad(np.asarray(obs)), pad(np.asarray(true_obs)), done)
    return loop.assemble_episode(_frames(*first), steps, pad(np.asarray(actions, np.float32)))


def explore_episode(env, cfg: Config, key, use_tg: bool) -> loop.Episode:
    k_reset, actions = loop.explore_start(cfg, key, use_tg)
    obs0, info0 = env.reset(seed=_seed(k_reset))
    seen, true = [], []
    fell = False
    for a in np.asarray(actions):
        o, _, fell, trunc, info = env.step(a)
        seen.append(o)
        true.append(info["true_obs"])
        if fell or trunc:
            break
    return episode_from_log(cfg, (obs0, info0["true_obs"]), actions[: len(seen)], seen, true, fell)


def _seed(k_reset) -> int:
    """A host robot's reset seed from an episode's reset key."""
    return int(jax.random.randint(k_reset, (), 0, 2**31 - 1))


class _Recorder:
    """Wraps an env to keep the true observations run_virtual does not log."""

    def __init__(self, env):
        self.env, self.true, self.first = env, [], None

    @property
    def dt(self) -> float:
        return self.env.dt

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.true, self.first = [], (obs, info["true_obs"])
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.true.append(out[4]["true_obs"])
        return out

    def episode(self, cfg: Config, log: realtime.Log) -> loop.Episode:
        """The episode `log` recorded (it fell if it ended early)."""
        fell = len(log.actions) < cfg.episode_steps
        return episode_from_log(cfg, self.first, np.asarray(log.actions), log.obs, self.true, fell)


def mpc_episode(env, planner: realtime.Planner, cfg: Config, key) -> loop.Episode:
    k_reset, k_plan = loop.mpc_keys(key)
    planner.restart(k_plan)
    rec = _Recorder(env)
    log = realtime.run_virtual(rec, planner, planner.schedule, cfg.episode_steps, cfg.state_frames, seed=_seed(k_reset))
    return rec.episode(cfg, log)


@dataclass(frozen=True)
class Prior:
    """Where a host run starts from: one run of an MJX `train` checkpoint (its newest intact step):
    the model (weights, normaliser, optimiser state) and, if asked, that run's newest episodes as
    prior data."""

    path: str
    run: int
    step: int  # the checkpoint step the model is from
    train: Any  # training.TrainState
    data: tuple | None = None  # (obs (N, T + 1, 18), actions (N, T, 12), length (N,)), oldest first

    def record(self) -> dict:
        """What the run folder records of it (the checkpoints' meta: a resume must name the same prior)."""
        return {"path": self.path, "run": self.run, "step": self.step,
                "episodes": 0 if self.data is None else int(self.data[2].shape[0])}


def load_prior(path, cfg: Config, run: int = 0, episodes: int = 0) -> Prior:
    """Run `run`'s model of the `train` checkpoint at `path`, and its `episodes` newest episodes
    (0: none), for a host run of `cfg`; a model of another shape is refused in one line."""
    prior_cfg, rs, meta = runner.load_run(path)
    if not 0 <= run < meta.runs:
        raise ConfigError(f"--init-run {run}: {path} holds runs 0..{meta.runs - 1}")
    if network.build(prior_cfg) != network.build(cfg):
        fields = [d for d in prior_cfg.differences(cfg) if d.startswith(("model.", "robot.history"))]
        raise ConfigError(f"--init-from: {path}'s model differs from this run's ({', '.join(fields) or 'its shape'})")
    one = jax.tree.map(lambda x: x[run], rs)
    data = None
    if not episodes:
        loop.no_prior_data(cfg)
    else:
        if (prior_cfg.episode_steps, prior_cfg.model.obs_delay) != (cfg.episode_steps, cfg.model.obs_delay):
            raise ConfigError("--prior-episodes: the prior's episodes must have this run's length and model.obs_delay "
                              f"({prior_cfg.episode_steps} vs {cfg.episode_steps} steps, obs_delay "
                              f"{prior_cfg.model.obs_delay} vs {cfg.model.obs_delay})")
        ids = np.asarray(B.episode_ids(one.buffer))
        held = int((ids >= 0).sum())
        if episodes > min(held, cfg.buffer.capacity):
            raise ConfigError(f"--prior-episodes {episodes}: {path} run {run} holds {held} episodes and this run's "
                              f"buffer {cfg.buffer.capacity} (buffer.capacity)")
        slots = np.argsort(ids)[-episodes:]  # the newest, oldest first
        data = tuple(np.asarray(x)[slots] for x in (one.buffer.obs, one.buffer.actions, one.buffer.length))
    return Prior(str(Path(path).resolve()), run, meta.done, one.train, data)


class HostRobotJob(host.Job):
    """The protocol of loop.phases(cfg) on a host robot `env` (one run): the in-graph learner's
    own pieces (loop.init_run, loop.add_episodes, loop.train_phase, loop.episode_keys, the TG
    switch), with its episodes stepped from Python."""

    kind = "model"
    sliced = loop.EPISODE_ARRAYS

    def __init__(self, cfg: Config, env, seed: int = 0, prior: Prior | None = None):
        if prior is None:
            loop.needs_prior(cfg)
        self.cfg, self.env, self.prior = cfg, env, prior
        self.model = network.build(cfg)
        self.knobs = loop.knobs(cfg)
        self.key = streams.run_keys(seed, 1)[0]  # run 0's key, as an MJX run's seed 0
        self.steps, self.labels = loop.phases(cfg), [{"seed": 0}]
        self.ident = {"keys": [np.asarray(self.key).tolist()]}
        if prior is not None:
            self.ident["prior"] = prior.record()
        self.robot = type(env).__name__
        self._init = jax.jit(lambda k: loop.init_run(cfg, self.model, k, self.knobs))
        self._train = jax.jit(lambda r: loop.train_phase(self.model, cfg, r)[0])
        self._add = jax.jit(lambda r, e: loop.add_episodes(r, e, cfg.model.obs_delay))
        self._keys = jax.jit(loop.episode_keys, static_argnums=1)
        self._metrics = jax.jit(jax.vmap(lambda e: episode_metrics(cfg, e)))
        self.planner = None

    def init(self):
        rs = self._init(self.key)
        if self.prior is None:
            return rs

        buf = rs.buffer
        if self.prior.data is not None:
            for obs, actions, length in zip(*self.prior.data):
                buf = B.add_episode(buf, obs, actions, length)  # data, not episodes of this run: counters stay
        return rs.replace(train=self.prior.train, buffer=buf)

    def template(self, done, meta):
        return jax.tree.map(lambda x: jax.ShapeDtypeStruct((1,) + x.shape, x.dtype), jax.eval_shape(self._init, self.key))

    def stored(self, rs):
        return jax.tree.map(lambda x: x[None], rs)

    def restored(self, tree, meta):
        return jax.tree.map(lambda x: x[0], tree)

    def prepare(self, rs, opts) -> None:
        self.planner = realtime.Planner(self.cfg, self.model, rs.train.best, use_tg=self.cfg.tg.enabled)

    def describe(self, i, rs) -> str:
        return f"{self.steps[i]:>7} (episodes {int(rs.episodes)}/{self.cfg.loop.total_episodes})"

    def step(self, i, rs, emit):
        kind, cfg = self.steps[i], self.cfg
        if kind == "train":
            return self._train(rs), [], ""
        n = cfg.explore.episodes if kind == "explore" else cfg.loop.episodes_per_round
        self.planner.params = rs.train.best
        use_tg = bool(cfg.tg.enabled)
        eps = [explore_episode(self.env, cfg, k, use_tg) if kind == "explore" else mpc_episode(self.env, self.planner, cfg, k)
               for k in self._keys(rs, n)]
        batch = jax.tree.map(lambda *x: jnp.stack(x), *eps)
        first, before = int(rs.episodes), int(rs.env_steps)
        rs = self._add(rs, batch)
        rows = results.episode_rows(jax.tree.map(lambda x: x[None], self._metrics(batch)), batch.length[None],
                                    first, np.array([before]), kind)
        return rs, rows, f"speed(m/s)={[r['mean_speed_const'] for r in rows]}"

    def finish(self, res, opts) -> None:
        print(f"learned on {self.robot}: {len(res.rows)} episodes", file=sys.stderr)


def learn(cfg: Config, env, opts: host.Options, prior: Prior | None = None) -> list[dict]:
    """The learning protocol on `env`, from `prior`'s model (and data) if given: metrics.jsonl and a
    checkpoint per phase in opts.out; resumable."""
    return host.run(HostRobotJob(cfg, env, opts.seed, prior), opts).rows


def drive(cfg: Config, env, params, on_wall_clock: bool, seed: int = 0) -> dict:
    """One MPC episode of a trained model on `env`: on the wall clock (control and planning
    threads, realtime.run_realtime) or on a virtual clock. Returns the episode's metrics and, on the
    wall clock, the plan latencies and deadline counts."""
    model = network.build(cfg)
    planner = realtime.Planner(cfg, model, params, key=jax.random.PRNGKey(seed))
    # one plan ahead, so that the first one on the wall clock is not a compile
    planner.replan(np.zeros((cfg.state_frames, 18)), 0, np.zeros((cfg.mpc.latency, 12)))
    planner.restart(jax.random.PRNGKey(seed))
    rec = _Recorder(env)
    run = realtime.run_realtime if on_wall_clock else realtime.run_virtual
    t0 = time.perf_counter()
    log = run(rec, planner, planner.schedule, cfg.episode_steps, cfg.state_frames, seed=seed)
    wall = time.perf_counter() - t0
    m = jax.tree.map(float, episode_metrics(cfg, rec.episode(cfg, log)))
    return {"clock": "wall" if on_wall_clock else "virtual", "wall_s": round(wall, 2),
            "return": round(m["return"], 4), "mean_speed_const": round(m["mean_speed_const"], 4),
            "fell": bool(m["fell"]), "latency_steps_used": sorted(set(log.plan_latency_steps)), **log.summary()}
