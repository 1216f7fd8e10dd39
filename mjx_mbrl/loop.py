"""Data collection around the robot (paper Sec. 2): initial exploration episodes.

(The collect/train alternation of the learning loop builds on these.)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl import cem, mpc, tg
from mjx_mbrl.config import Config
from mjx_mbrl.robot import Robot
from mjx_mbrl.rollout import rollout


@struct.dataclass
class Episode:
    obs: jax.Array  # (T + 1, 18): the reset observation, then one per step
    actions: jax.Array  # (T, 12) as commanded (before the robot's clipping)
    length: jax.Array  # () valid transitions: T, or the step of the fall
    fell: jax.Array  # () bool
    qpos: jax.Array  # (T + 1, nq) for rendering


def exploration_actions(key, cfg: Config, steps: int):
    """(steps, 12): the nominal TG action plus smooth noise on residuals and phase rates."""
    ex = cfg.explore
    std = jnp.array([ex.swing_std] * 4 + [ex.extension_std] * 4 + [ex.rate_std] * 4)
    noise = cem.correlated_noise(key, (steps, 12), ex.gamma)
    return tg.nominal_action(cfg.tg) + std * noise


def run_episode(robot: Robot, state0, actions) -> Episode:
    """Execute recorded actions (T, 12) from a reset state; frozen steps after a fall are kept
    but excluded from `length`."""
    final, (obs, qpos, done) = rollout(robot.step, state0, actions, lambda s, a: (s.obs, s.data.qpos, s.done))
    first_done = jnp.argmax(done)
    length = jnp.where(jnp.any(done), first_done + 1, actions.shape[0])
    return Episode(
        obs=jnp.concatenate([state0.obs[None], obs]), actions=actions, length=length, fell=jnp.any(done),
        qpos=jnp.concatenate([state0.data.qpos[None], qpos]))


def explore_episode(robot: Robot, cfg: Config, key) -> Episode:
    k_reset, k_act = jax.random.split(key)
    return run_episode(robot, robot.reset(k_reset), exploration_actions(k_act, cfg, cfg.episode_steps))


def mpc_episode(robot: Robot, cfg: Config, ctrl: mpc.Controller, key, mean0=None):
    """One episode under MPC from a reset state. The TG's nominal action runs while the first plan
    is computed and seeds the first warm start. Returns (Episode, mpc.EpisodeResult)."""
    k_reset, k_plan = jax.random.split(key)
    state0 = robot.reset(k_reset)
    nominal = tg.nominal_action(cfg.tg)
    if mean0 is None:
        mean0 = jnp.tile(nominal, (cfg.cem.horizon, 1))
    initial = jnp.tile(nominal, (cfg.mpc.latency, 1))
    res = mpc.episode(cfg.mpc, cfg.cem, ctrl, robot.step, state0, k_plan, cfg.episode_steps, initial, mean0,
                      record=lambda s, a: (s.obs, s.data.qpos, s.done), predict=lambda s: s.history[-1])
    obs, qpos, done = res.record
    length = jnp.where(jnp.any(done), jnp.argmax(done) + 1, cfg.episode_steps)
    ep = Episode(obs=jnp.concatenate([state0.obs[None], obs]), actions=res.actions, length=length,
                 fell=jnp.any(done), qpos=jnp.concatenate([state0.data.qpos[None], qpos]))
    return ep, res
