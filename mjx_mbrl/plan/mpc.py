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

The timing is one value, `Schedule`, that this in-graph episode and both host clocks
(robots/realtime.py: a virtual one and the wall clock) read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.plan import cem
from mjx_mbrl.core.config import MPC_MODES, MPCConfig
from mjx_mbrl.core.rollout import rollout


@dataclass(frozen=True)
class Schedule:
    """The receding-horizon timing (static: it sets shapes). Every K = `replan_every` control steps,
    at step t, a plan starts from the observation of step t - D (D = `delay`, the observation's
    lag), caught up through the actions of steps t - D .. t - 1 (`caught_up`) and predicted through
    the L = `latency` actions queued for t .. t + L - 1 (`queued`); it lands at t + L (`lands`) and
    sets the actions from there on. Before the first plan lands, steps -D .. L - 1 (`seeded`) hold
    the nominal action (the first D stand for the actions before the episode's start)."""

    replan_every: int
    latency: int
    delay: int = 0

    @classmethod
    def of(cls, timing: MPCConfig, delay: int = 0) -> "Schedule":
        return cls(timing.replan_every, timing.latency, delay)

    def with_latency(self, latency: int) -> "Schedule":
        """The same schedule for a plan made for another latency (the wall clock's measured one)."""
        return replace(self, latency=latency)

    def replans(self, t: int) -> bool:
        return t % self.replan_every == 0

    def cycles(self, steps: int) -> int:
        return math.ceil(steps / self.replan_every)

    def seeded(self) -> range:
        return range(-self.delay, self.latency)

    def caught_up(self, t: int) -> range:
        return range(t - self.delay, t)

    def queued(self, t: int) -> range:
        return range(t, t + self.latency)

    def given(self, t: int) -> range:
        """The steps whose actions a plan started at t is handed: caught_up(t), then queued(t)."""
        return range(t - self.delay, t + self.latency)

    def lands(self, t: int) -> int:
        return t + self.latency

    def execute(self, queue, plan, ideal):
        """In the graph, one cycle from step t: the K actions it executes (queued(t) from `queue`
        (L, A), then the plan's from lands(t) on; ideal mode: the plan's from t) and the queue of
        the next cycle (the plan's entries for queued(t + K))."""
        K, L = self.replan_every, self.latency
        executed = jnp.where(ideal, plan[:K], jnp.concatenate([queue, plan[: K - L]], 0))
        return executed, plan[K - L: K]  # plan[j] is step lands(t) + j's action


@struct.dataclass
class Controller:
    """The planner's side: how it sees the environment, and the planner (which holds what it plans
    through, cem.CEM.step, and for, cem.CEM.reward)."""

    observe: Callable = struct.field(pytree_node=False)  # env state -> planner state
    planner: cem.CEM = None
    # control steps the observed planner state lags the env: every cycle first rolls it forward
    # through the last `delay` executed actions (observe(env) must describe step t - delay)
    delay: int = struct.field(pytree_node=False, default=0)


@struct.dataclass
class EpisodeResult:
    record: object  # record(env state, action) per executed step, (T, ...)
    actions: jax.Array  # (T, A) executed
    rewards: jax.Array  # (T,) reward of each executed step on the true state


def mode_index(name: str) -> jax.Array:
    return jnp.int32(MPC_MODES.index(name))


IDEAL, SYNC, ASYNC = (MPC_MODES.index(m) for m in ("ideal", "sync", "async"))


def plan_start(step: Callable, observed, recent, queue, mode, valid=None):
    """Where a cycle's plan starts. `observed` (the planner's view of the env) shows step t - D:
    catch it up through `recent` (D, A), the actions executed since; in async mode, predict the
    state at t + L through `queue` (L, A), the actions that execute while the plan is computed
    (only its first `valid` rows, when given: a host queue padded to its longest). Other modes
    plan from the caught-up observation."""
    if recent.shape[0]:
        observed = rollout(step, observed, recent)[0]
    if valid is None:
        predicted = rollout(step, observed, queue)[0]
    else:
        def masked(s, x):
            i, a = x
            return jax.tree.map(lambda new, old: jnp.where(i < valid, new, old), step(s, a), s)
        predicted = rollout(masked, observed, (jnp.arange(queue.shape[0]), queue))[0]
    return jax.tree.map(lambda a, b: jnp.where(mode == ASYNC, a, b), predicted, observed)


def plan_cycle(planner: cem.CEM, ps: cem.PlannerState, observed, recent, queue, plan_knobs: cem.Knobs, mode, replan_every: int,
               valid=None):
    """One MPC cycle's planning, the same in the graph (`episode`) and on the host (robots/realtime.py):
    the plan's start (`plan_start`), the plan, and the planner state warm-started for the cycle
    `replan_every` steps later. Returns (next planner state, plan (H, A))."""
    start = plan_start(planner.step, observed, recent, queue, mode, valid)
    ps, res = planner.plan(ps, start, plan_knobs)
    return planner.warm_start(ps, replan_every, plan_knobs.horizon), res.mean


def episode(schedule: Schedule, ctrl: Controller, env_step: Callable, env0, ps0: cem.PlannerState, steps: int,
            initial_actions, plan_knobs: cem.Knobs, mode, record: Callable = lambda s, a: None) -> EpisodeResult:
    """Run `steps` control steps of MPC on the environment, on `schedule` (its delay is ctrl.delay).

    initial_actions (D + L, A): the actions of schedule.seeded() (ideal mode: the L are never
    executed); ps0 is the first plan's start (warm start and key: cycle c plans with
    fold_in(ps0.key, c)); plan_knobs the CEM knobs; mode an index into MPC_MODES (traced)."""
    if schedule.delay != ctrl.delay:
        raise ValueError(f"the schedule's observation delay ({schedule.delay}) is not the controller's ({ctrl.delay})")
    K, D = schedule.replan_every, schedule.delay
    planner = ctrl.planner

    def cycle(carry, c):
        env, queue, ps, recent = carry
        ps, plan = plan_cycle(planner, ps, ctrl.observe(env), recent, queue, plan_knobs, mode, K)
        executed, queue = schedule.execute(queue, plan, mode == IDEAL)

        def env_record(s, a):
            return record(s, a), planner.reward(ctrl.observe(s), a)

        env, (rec, rew) = rollout(env_step, env, executed, env_record)
        recent = jnp.concatenate([recent, executed], 0)[executed.shape[0]:]  # caught_up(t + K)
        return (env, queue, ps, recent), (rec, executed, rew)

    initial_actions = jnp.asarray(initial_actions)
    init = (env0, initial_actions[D: D + schedule.latency], ps0, initial_actions[:D])
    _, (rec, acts, rew) = jax.lax.scan(cycle, init, jnp.arange(schedule.cycles(steps)))
    flat = lambda x: x.reshape((-1,) + x.shape[2:])[:steps]
    return EpisodeResult(record=jax.tree.map(flat, rec), actions=flat(acts), rewards=flat(rew))
