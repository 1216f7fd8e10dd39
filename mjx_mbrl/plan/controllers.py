"""The Minitaur's controllers for `mpc.episode`: what the planner plans through (the learned
dynamics model, or the true MJX simulator as an oracle) and for (the configured task's reward)."""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.model import fused
from mjx_mbrl.core import tasks
from mjx_mbrl.core.config import Config
from mjx_mbrl.plan import fused_plan
from mjx_mbrl.plan.cem import CEM
from mjx_mbrl.plan.mpc import Controller


@struct.dataclass
class ModelState:
    """What the learned model plans through: the observation history and the step count."""

    history: jax.Array  # (H, obs.DIM)
    t: jax.Array  # () int32 control steps since the episode began


def task_reward(cfg: Config) -> Callable:
    """reward(state with .history and .t, action): the configured task on the newest observation."""
    dt = cfg.robot.control_dt
    return lambda s, a: tasks.reward(s.history, a, s.t * dt, cfg.task, dt)[0]


def model_controller(cfg: Config, model, params, low, high) -> Controller:
    """Plan through the learned dynamics model (the paper's controller); with cem.rollout=fused
    the planner's rollouts run fused (a Pallas kernel on a GPU, see mjx_mbrl.fused), with
    fused_plan the whole plan (one kernel on a GPU, plan/fused_plan.py); off a GPU both as the
    carried rollout. An ensemble of one hidden layer plans through its members' mean as one
    network (Dynamics.merged)."""
    model, params = model.merged(params)
    f = model.spec.history  # the model sees the newest f observations; the state may keep more

    def step(s, a):
        new = model.step(params, s.history[-f:], a)[-1]
        return ModelState(jnp.concatenate([s.history[1:], new[None]], 0), s.t + 1)
    batch = sampler = whole = None
    c, gpu = cfg.cem, jax.default_backend() == "gpu"
    if c.rollout == "fused_plan" and gpu:
        whole = fused_plan.model_planner(model, params, cfg.task, dtype=jnp.dtype(c.fused_dtype),
                                         block=c.fused_block)
    elif c.rollout == "fused_sample" and gpu:
        sampler = fused.model_sampler(model, params, jnp.dtype(c.fused_dtype), c.fused_block)
    elif c.rollout != "xla":
        batch = fused.model_rollout(model, params, "pallas" if gpu else "scan", jnp.dtype(c.fused_dtype),
                                    c.fused_block, c.unroll)
    d = cfg.model.obs_delay  # the observation history shows step t - d: mpc.episode catches it up
    return Controller(observe=lambda rs: ModelState(rs.history, rs.t - d),
                      planner=CEM(cfg.cem, step, task_reward(cfg), low, high, batch, sampler, whole),
                      delay=d)


def oracle_controller(cfg: Config, robot) -> Controller:
    """Plan through the true MJX simulator: an upper bound on what a learned model can give."""
    return Controller(observe=lambda rs: rs,
                      planner=CEM(cfg.cem, robot.step, task_reward(cfg), robot.action_low, robot.action_high))
