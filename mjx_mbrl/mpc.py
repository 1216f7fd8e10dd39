"""Receding-horizon control with planning latency (paper Sec. 3.3, Fig. 2), one episode as one scan.

Every K control steps (a cycle starting at step t) the planner starts; its plan is ready L steps
later, and until then the previous plan keeps executing. Modes:
  ideal  no latency: the plan applies from the state it was computed on (L = 0);
  sync   plan from the observed s_t, apply from t + L (Fig. 2a);
  async  plan from s_hat_{t+L}: s_t rolled forward through the planner's model with the actions
         that will execute during the latency, apply from t + L (Fig. 2b).
The controller is generic: the environment (true robot, or a toy system) and the planner's model
(learned dynamics, or the true simulator as an oracle) are passed in as functions.

The mode is a traced value (an index into MPC_MODES), so that a sweep compares modes inside one
compiled graph: every cycle keeps a queue of L = mpc.latency actions, and the mode selects which
start state the plan is made from and which actions execute.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl import cem
from mjx_mbrl.config import MPC_MODES, CEMConfig, MPCConfig
from mjx_mbrl.rollout import rollout


@struct.dataclass
class Controller:
    """The planner's side: what it plans through and for."""

    observe: Callable = struct.field(pytree_node=False)  # env state -> planner state
    step: Callable = struct.field(pytree_node=False)  # planner state, action -> planner state
    reward: Callable = struct.field(pytree_node=False)  # planner state (after the step), action -> ()
    low: jax.Array = None  # (A,) action bounds
    high: jax.Array = None


@struct.dataclass
class EpisodeResult:
    record: object  # record(env state, action) per executed step, (T, ...)
    actions: jax.Array  # (T, A) executed
    rewards: jax.Array  # (T,) reward of each executed step on the true state


def mode_index(name: str) -> jax.Array:
    return jnp.int32(MPC_MODES.index(name))


IDEAL, SYNC, ASYNC = (MPC_MODES.index(m) for m in ("ideal", "sync", "async"))


def episode(mpc: MPCConfig, cfg: CEMConfig, ctrl: Controller, env_step: Callable, env0, key,
            steps: int, initial_actions, mean0, record: Callable = lambda s, a: None,
            mode=None, plan_knobs: cem.Knobs | None = None) -> EpisodeResult:
    """Run `steps` control steps of MPC on the environment.

    initial_actions (L, A) execute while the first plan is computed (ideal mode: never); mean0
    (H, A) is the first warm start. mode (default mpc.mode) is an index into MPC_MODES, plan_knobs
    (default cfg's) the CEM knobs. Cycle c draws its CEM key as fold_in(key, c)."""
    K, L = mpc.replan_every, mpc.latency
    cycles = math.ceil(steps / K)
    mode = mode_index(mpc.mode) if mode is None else mode
    kn = cem.knobs(cfg) if plan_knobs is None else plan_knobs

    def cycle(carry, c):
        env, queue, mean = carry
        observed = ctrl.observe(env)
        predicted = rollout(ctrl.step, observed, queue)[0]
        start = jax.tree.map(lambda a, b: jnp.where(mode == ASYNC, a, b), predicted, observed)
        res = cem.plan(cfg, ctrl.step, ctrl.reward, start, mean, jax.random.fold_in(key, c), ctrl.low, ctrl.high, kn)
        plan = res.mean
        executed = jnp.where(mode == IDEAL, plan[:K], jnp.concatenate([queue, plan[: K - L]], 0))

        def env_record(s, a):
            return record(s, a), ctrl.reward(ctrl.observe(s), a)

        env, (rec, rew) = rollout(env_step, env, executed, env_record)
        return (env, plan[K - L: K], cem.shift(plan, K, kn.horizon)), (rec, executed, rew)

    init = (env0, jnp.asarray(initial_actions)[:L], mean0)
    _, (rec, acts, rew) = jax.lax.scan(cycle, init, jnp.arange(cycles))
    flat = lambda x: x.reshape((-1,) + x.shape[2:])[:steps]
    return EpisodeResult(record=jax.tree.map(flat, rec), actions=flat(acts), rewards=flat(rew))
