"""The learning loop (paper Sec. 2): exploration, MPC episodes, and the collect/train alternation as
pure per-phase functions of a per-seed RunState.

`Knobs` holds what a sweep varies inside one compiled graph (CEM gamma, horizon and iterations,
the MPC mode, the loss's n, TG on or off) as traced values; a RunState carries its own, so a batch
of RunStates with different knobs is one vmapped learning run per setting and seed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.model import buffer, training
from mjx_mbrl.plan import cem, controllers, mpc
from mjx_mbrl.sim import realism, tg
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.core import streams
from mjx_mbrl.core.rollout import rollout


@struct.dataclass
class Knobs:
    plan: cem.Knobs
    mode: jax.Array  # () int32 index into config.MPC_MODES
    multi_step: jax.Array  # () int32 the loss's n, <= model.multi_step
    use_tg: jax.Array  # () bool: the TG on (False: the planner commands leg poses directly)
    sim: realism.Knobs  # the rough simulator's noise, delay and ranges (unused on the ideal robot)


def knobs(cfg: Config) -> Knobs:
    """The config's own values, built once at the top (runner, sweep, zero-shot) and passed down."""
    return Knobs(cem.knobs(cfg.cem), mpc.mode_index(cfg.mpc.mode), jnp.int32(cfg.model.multi_step),
                 jnp.asarray(cfg.tg.enabled), realism.knobs(cfg.sim))


@struct.dataclass
class Episode:
    obs: jax.Array  # (T + 1, 18): the reset observation, then one per step (as the controller saw it)
    true_obs: jax.Array  # (T + 1, 18): the same of the true state (== obs on the ideal robot)
    actions: jax.Array  # (T, 12) as executed (inside the action bounds)
    length: jax.Array  # () valid transitions: T, or the step of the fall
    fell: jax.Array  # () bool
    qpos: jax.Array  # (T + 1, nq) for rendering
    command: jax.Array  # (T, 8) the motor angles commanded at each step


def exploration_actions(key, cfg: Config, steps: int, use_tg):
    """(steps, 12): the nominal TG action plus smooth noise on residuals and phase rates, clipped
    to the action bounds (without the TG: noise around the standing pose, rates fixed)."""
    ex = cfg.explore
    std = jnp.array([ex.swing_std] * 4 + [ex.extension_std] * 4 + [ex.rate_std] * 4)
    noise = cem.correlated_noise(key, (steps, 12), ex.gamma)
    return jnp.clip(tg.nominal_action(cfg.tg) + std * noise, *tg.bounds(cfg.robot, cfg.tg, use_tg))


@struct.dataclass
class Frame:
    """What an episode keeps of one state: the reset's, or each step's (`frame`); a host robot
    fills the same fields."""

    obs: jax.Array  # (18,) as the controller saw it
    true_obs: jax.Array  # (18,)
    qpos: jax.Array  # (nq,)
    done: jax.Array  # () bool: fallen
    command: jax.Array  # (8,) the motor angles commanded


def frame(s, a=None) -> Frame:
    """A robot state's Frame (a rollout's record)."""
    return Frame(s.obs, s.true_obs, s.data.qpos, s.done, s.data.ctrl)


def assemble_episode(first: Frame, steps: Frame, actions) -> Episode:
    """An Episode from the reset's frame and the per-step frames (T, ...) of `actions` (T, 12);
    steps after a fall (frozen on MJX, repeats on a host robot) are kept but excluded from
    `length`. The one assembly for MJX, host robots and the baselines' policies."""
    done = steps.done
    length = jnp.where(jnp.any(done), jnp.argmax(done) + 1, actions.shape[0])
    return Episode(obs=jnp.concatenate([first.obs[None], steps.obs]),
                   true_obs=jnp.concatenate([first.true_obs[None], steps.true_obs]), actions=actions, length=length,
                   fell=jnp.any(done), qpos=jnp.concatenate([first.qpos[None], steps.qpos]), command=steps.command)


def run_episode(robot: Robot, state0, actions) -> Episode:
    """Execute recorded actions (T, 12) from a reset state."""
    _, steps = rollout(robot.step, state0, actions, frame)
    return assemble_episode(frame(state0), steps, actions)


def explore_start(cfg: Config, key, use_tg):
    """An exploration episode's reset key and actions (T, 12), on MJX and on a host robot alike."""
    k_reset, k_act = jax.random.split(key)
    return k_reset, exploration_actions(k_act, cfg, cfg.episode_steps, use_tg)


def mpc_keys(key):
    """An MPC episode's (reset key, planner key), on MJX and on a host robot alike."""
    return jax.random.split(key)


def explore_episode(robot: Robot, cfg: Config, key, knobs: Knobs) -> Episode:
    k_reset, actions = explore_start(cfg, key, knobs.use_tg)
    return run_episode(robot, robot.reset(k_reset, knobs.use_tg, knobs.sim), actions)


def mpc_episode(robot: Robot, cfg: Config, ctrl: mpc.Controller, key, knobs: Knobs):
    """One episode under MPC from a reset state. The TG's nominal action runs while the first plan
    is computed and seeds the first warm start. Returns (Episode, mpc.EpisodeResult)."""
    k_reset, k_plan = mpc_keys(key)
    state0 = robot.reset(k_reset, knobs.use_tg, knobs.sim)
    nominal = tg.nominal_action(cfg.tg)
    ps0 = ctrl.planner.init(jnp.tile(nominal, (cfg.cem.horizon, 1)), k_plan)
    schedule = mpc.Schedule.of(cfg.mpc, ctrl.delay)
    initial = jnp.tile(nominal, (len(schedule.seeded()), 1))
    res = mpc.episode(schedule, ctrl, robot.step, state0, ps0, cfg.episode_steps, initial, knobs.plan, knobs.mode,
                      record=frame)
    return assemble_episode(frame(state0), res.record, res.actions), res


# -- the learning loop: pure per-phase functions of a per-seed RunState --------------------------------


@struct.dataclass
class RunState:
    buffer: object  # buffer.Buffer
    train: object  # training.TrainState
    key: jax.Array
    episodes: jax.Array  # () int32 episodes collected
    env_steps: jax.Array  # () int32 valid transitions collected
    knobs: Knobs  # this run's setting


# a RunState's arrays whose axis 1 (after the runs' axis) is the buffer's episode slot: a checkpoint
# writes each episode once (checkpoint.save's `sliced`)
EPISODE_ARRAYS = ("buffer.obs", "buffer.actions")


def phases(cfg: Config) -> list[str]:
    """explore, then (train, collect) per round, then a last train so the saved model saw all data.
    Without exploration (explore.episodes = 0: a run that starts from a prior model) the prior
    plans the first round: (collect, train) per round."""
    rounds = (cfg.loop.total_episodes - cfg.explore.episodes) // cfg.loop.episodes_per_round
    if cfg.explore.episodes == 0:
        return ["collect", "train"] * rounds
    return ["explore"] + ["train", "collect"] * rounds + ["train"]


def needs_prior(cfg: Config) -> None:
    """A learning run with no exploration has no data for its first model, one that retrains only
    the last layer no hidden layers or normaliser to keep, and one that weighs a prior's episodes
    none of them: refuse them unless the run starts from a prior model (--init-from)."""
    if cfg.explore.episodes == 0:
        raise ConfigError("explore.episodes=0 needs a model to plan the first round: give --init-from RUN_DIR "
                          "(with --robot pybullet)")
    if cfg.model.finetune == "last":
        raise ConfigError("model.finetune=last keeps a prior model's hidden layers: give --init-from RUN_DIR "
                          "(with --robot pybullet)")
    no_prior_data(cfg)


def no_prior_data(cfg: Config) -> None:
    """model.prior_weight weighs episodes the run did not collect: refuse it where there are none."""
    if cfg.model.prior_weight != 1.0:
        raise ConfigError("model.prior_weight weighs a prior's episodes: give --init-from RUN_DIR "
                          "--prior-episodes N (with --robot pybullet)")


def init_run(cfg: Config, model, key, knobs: Knobs) -> RunState:
    k_model, k_run = jax.random.split(key)
    spec = model.spec
    return RunState(
        buffer=buffer.empty(cfg.buffer.capacity, cfg.episode_steps, spec.obs_dim, spec.act_dim),
        train=training.init_train_state(model, cfg.model, k_model), key=k_run,
        episodes=jnp.zeros((), jnp.int32), env_steps=jnp.zeros((), jnp.int32), knobs=knobs)


def add_episodes(rs: RunState, eps: Episode, obs_delay: int = 0) -> RunState:
    """Episodes into the buffer, each observed transition paired with the action that produced
    it when the learner takes its observations to lag by `obs_delay` (model.obs_delay) steps."""
    buf = rs.buffer
    for i in range(eps.length.shape[0]):
        buf = buffer.add_episode(buf, eps.obs[i], buffer.pair_actions(eps.actions[i], obs_delay), eps.length[i])
    return rs.replace(buffer=buf, episodes=rs.episodes + eps.length.shape[0],
                      env_steps=rs.env_steps + jnp.sum(eps.length))


def episode_keys(rs: RunState, n: int):
    """(n, 2): the keys of the next n episodes, one stream per episode index, so that results do not
    depend on how phases are batched, nor on which robot (MJX in the graph, a host robot) runs them."""
    return jax.vmap(lambda i: jax.random.fold_in(rs.key, i))(rs.episodes + jnp.arange(n))


def explore_phase(robot: Robot, cfg: Config, rs: RunState):
    """Initial exploration episodes (vmapped); returns (state, episodes)."""
    eps = jax.vmap(lambda k: explore_episode(robot, cfg, k, rs.knobs))(episode_keys(rs, cfg.explore.episodes))
    return add_episodes(rs, eps, cfg.model.obs_delay), eps


def train_phase(model, cfg: Config, rs: RunState):
    """Retrain the model on everything in the buffer; returns (state, training metrics)."""
    key = jax.random.fold_in(jax.random.fold_in(rs.key, streams.TRAIN), rs.episodes)
    train, metrics = training.train(model, cfg.model, rs.train, rs.buffer, key,
                                    training.Phase(rs.knobs.multi_step, own_episodes=rs.episodes))
    return rs.replace(train=train), metrics


def model_episodes(robot: Robot, model, cfg: Config, params, keys, knobs: Knobs):
    """MPC episodes (vmapped over keys) planned through the learned model with `params`."""
    ctrl = controllers.model_controller(cfg, model, params, *robot.bounds(knobs.use_tg))
    return jax.vmap(lambda k: mpc_episode(robot, cfg, ctrl, k, knobs=knobs))(keys)


def collect_phase(robot: Robot, model, cfg: Config, rs: RunState):
    """One round of MPC episodes with the current best model (vmapped: the model is fixed within a
    round); returns (state, episodes, planner results)."""
    eps, res = model_episodes(robot, model, cfg, rs.train.best, episode_keys(rs, cfg.loop.episodes_per_round),
                              rs.knobs)
    return add_episodes(rs, eps, cfg.model.obs_delay), eps, res
