"""Off the graph: the paper's asynchronous controller (Sec. 3.3, Fig. 2b) driving an
external, stateful robot or simulator through gymnasium's interface, on a real or a virtual clock.

Both clocks keep the schedule the in-graph episode keeps (`mpc.Schedule`): every K control steps
(at step t) the planner takes the newest observation history, predicts the state at t + L with
the learned model and the L actions already scheduled for t .. t + L - 1, plans from it, and its
plan is scheduled from step t + L on. The control side applies, at every step, whatever the
schedule holds for that step; it never waits for the planner. `_Actions` is the host's form of
the schedule (an action per step) and `_apply` one control step; the clocks differ only in when
a plan lands:

- `run_virtual`: a virtual clock. The environment waits while the planner works and the latency
  is exactly L steps, so a run is reproducible and equals `mpc.episode`'s async mode step for step.
- `run_realtime`: two threads on the wall clock. The control thread steps the environment every
  `env.dt` seconds (its control step); the planning thread plans from the newest observation with L set from the plan
  latencies it has measured so far (their maximum, rounded up to whole steps, at least the
  schedule's latency). A plan that lands after the step it was meant to start at has missed
  its deadline: its first entries are already past and are dropped (counted), and until a plan
  lands the schedule's last action repeats (counted as steps without a plan).

`Planner` wraps the jitted CEM with the latency prediction; any object with the same `nominal`
and `replan` works (tests use planners whose plans and delays are known).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.plan import cem, controllers, mpc
from mjx_mbrl.plan.mpc import Schedule
from mjx_mbrl.sim import tg


@dataclass
class Log:
    """What one episode did: per step the action applied and the observation after it."""

    actions: list = field(default_factory=list)
    obs: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    plan_latency_s: list = field(default_factory=list)  # wall time of each plan
    plan_start_step: list = field(default_factory=list)  # the step whose observation each plan used
    plan_latency_steps: list = field(default_factory=list)  # L each plan was made for
    plan_landed_step: list = field(default_factory=list)  # the first step whose action it could still set
    late_entries: int = 0  # planned actions dropped because their step had passed
    steps_without_plan: int = 0  # steps that repeated the schedule's last action
    overruns: int = 0  # control steps that started late on the wall clock

    def planned(self, took: float, t: int, latency: int, landed: int) -> None:
        self.plan_latency_s.append(took)
        self.plan_start_step.append(t)
        self.plan_latency_steps.append(latency)
        self.plan_landed_step.append(landed)

    def summary(self) -> dict:
        lat = np.asarray(self.plan_latency_s) * 1e3
        return {"steps": len(self.actions), "plans": len(lat), "late_entries": self.late_entries,
                "steps_without_plan": self.steps_without_plan, "overruns": self.overruns,
                "plan_ms_median": round(float(np.median(lat)), 2) if lat.size else None,
                "plan_ms_p95": round(float(np.percentile(lat, 95)), 2) if lat.size else None,
                "plan_ms_max": round(float(lat.max()), 2) if lat.size else None}


class Planner:
    """The learned model's CEM planner for a host loop: `replan(history (F, 18), t, queue (D + L, 12))`
    -> the plan (H, 12) from the state predicted for step t + D + L (mpc.plan_cycle, as in the graph). `params` (the model's weights) can
    be replaced between plans, and L can change, without a new compile."""

    def __init__(self, cfg, model, params, use_tg: bool | None = None, key=None):
        self.cfg, self.params = cfg, params
        use_tg = cfg.tg.enabled if use_tg is None else use_tg  # by default as the config says
        low, high = tg.bounds(cfg.robot, cfg.tg, jnp.asarray(use_tg))
        plan_knobs = cem.knobs(cfg.cem)
        self.nominal = np.asarray(tg.nominal_action(cfg.tg))
        make = lambda p: controllers.model_controller(cfg, model, p, low, high).planner
        ps = make(params).init(jnp.tile(tg.nominal_action(cfg.tg), (cfg.cem.horizon, 1)),
                               jax.random.PRNGKey(0) if key is None else key)
        # committed, as every plan's output is: jit compiles committed and uncommitted inputs apart
        self._commit = lambda x: jax.device_put(x, jax.local_devices()[0])
        self._ps = self._commit(ps)

        self.max_latency = cfg.cem.horizon - cfg.mpc.replan_every  # a plan must outlast its cycle
        delay = cfg.model.obs_delay  # the first `delay` queue rows: actions since the late observation
        self.schedule = Schedule.of(cfg.mpc, delay)  # the one its plans are made for

        @jax.jit
        def replan(ps, params, history, t, queue, n):
            # the queue is padded to max_latency rows; its rows from n on are skipped
            planner = make(params)
            return mpc.plan_cycle(planner, ps, controllers.ModelState(history, t), queue[:delay], queue[delay:], plan_knobs,
                                  mpc.ASYNC, cfg.mpc.replan_every, valid=n - delay)

        self._replan = replan

    def replan(self, history, t: int, queue) -> np.ndarray:
        """history: the newest observations, of step t; queue: (D + L, 12), the D = model.obs_delay
        actions applied since step t (the observation's lag), then the L that run before the plan
        lands; D + L <= max_latency (one compile for every L). The cycle is mpc.plan_cycle's."""
        queue = np.asarray(queue, np.float32).reshape(-1, 12)
        if len(queue) > self.max_latency:
            raise ValueError(f"a latency of {len(queue)} steps leaves the plan nothing to do (at most {self.max_latency})")
        padded = np.concatenate([queue, np.zeros((self.max_latency - len(queue), 12), np.float32)])
        self._ps, plan = self._replan(self._ps, self.params, jnp.asarray(history, jnp.float32), jnp.int32(t),
                                      jnp.asarray(padded), jnp.int32(len(queue)))
        return np.asarray(plan)

    def restart(self, key) -> None:
        """A new episode: the warm start back to the nominal gait, the key stream from `key`."""
        self._ps = self._commit(self._ps.replace(mean=jnp.tile(jnp.asarray(self.nominal), (self.cfg.cem.horizon, 1)),
                                                 key=key, count=jnp.zeros((), jnp.int32)))  # std: reset by warm starts


def _history(frames: list, n: int) -> np.ndarray:
    return np.stack(frames[-n:])


class _Actions:
    """The schedule on the host: the action of each step, the nominal one for schedule.seeded()."""

    def __init__(self, schedule: Schedule, nominal):
        self.nominal = np.asarray(nominal)
        self.by_step = {s: nominal for s in schedule.seeded()}

    def given(self, schedule: Schedule, t: int) -> np.ndarray:
        """(D + L, A): what a plan started at t is handed (schedule.given(t)); a step no plan has
        reached yet (the wall clock's longer latency) holds the newest scheduled action."""
        newest = self.by_step[max(self.by_step)]
        rows = [self.by_step.get(s, newest) for s in schedule.given(t)]
        return np.stack(rows) if rows else np.zeros((0,) + self.nominal.shape)

    def land(self, schedule: Schedule, t: int, plan, now: int) -> int:
        """The plan started at t from schedule.lands(t) on, but not for steps < now (their actions
        are taken): returns how many of its entries came too late."""
        late = 0
        for j in range(len(plan)):
            s = schedule.lands(t) + j
            if s < now:
                late += 1
            else:
                self.by_step[s] = plan[j]
        return late

    def take(self, t: int) -> tuple[np.ndarray, bool]:
        """Step t's action, and whether a plan set it (else the newest scheduled action repeats)."""
        if t in self.by_step:
            return self.by_step[t], True
        return self.by_step[max(s for s in self.by_step if s < t)], False


def _apply(env, action, log: Log) -> tuple[np.ndarray, bool]:
    """One control step: returns the observation after it and whether the episode ended."""
    obs, reward, terminated, truncated, _ = env.step(action)
    log.actions.append(np.asarray(action))
    log.obs.append(np.asarray(obs))
    log.rewards.append(float(reward))
    return np.asarray(obs), terminated or truncated


def run_virtual(env, planner, schedule: Schedule, steps: int, frames: int, **reset) -> Log:
    """One episode on a virtual clock: exactly `schedule.latency` steps between a plan's
    observation and its first action; equals mpc.episode(mode=async) given the same planner and
    environment. With schedule.delay = D (model.obs_delay: the observations lag the robot by D
    steps), each plan predicts from step t - D through the D actions applied since. reset: env.reset's
    keywords (seed, options)."""
    obs, _ = env.reset(**reset)
    seen = [np.asarray(obs)] * frames
    actions, log = _Actions(schedule, planner.nominal), Log()
    for t in range(steps):
        if schedule.replans(t):
            t0 = time.perf_counter()
            plan = planner.replan(_history(seen, frames), t - schedule.delay, actions.given(schedule, t))
            log.planned(time.perf_counter() - t0, t, schedule.latency, t)  # the environment waited for it
            actions.land(schedule, t, plan, t)
        obs, done = _apply(env, actions.take(t)[0], log)
        seen.append(obs)
        if done:
            break
    return log


class _Shared:
    """What the two threads share, behind one lock."""

    def __init__(self, frames, first_obs, actions: _Actions):
        self.lock = threading.Lock()
        self.seen = [np.asarray(first_obs)] * frames
        self.step = 0  # observations of steps < step have been seen
        self.taken = 0  # the actions of steps < taken have been read from the schedule
        self.actions = actions
        self.done = False
        self.new_obs = threading.Condition(self.lock)


def run_realtime(env, planner, schedule: Schedule, steps: int, frames: int, **reset) -> Log:
    """One episode on the wall clock: the control thread steps `env` every env.dt s; the planning
    thread plans whenever a cycle starts (schedule.replans), for the latency it has measured (at
    least schedule.latency steps); the delay and `reset` as in run_virtual."""
    dt = env.dt
    obs, _ = env.reset(**reset)
    sh = _Shared(frames, obs, _Actions(schedule, planner.nominal))
    log = Log()
    measured = [0.0]
    longest = getattr(planner, "max_latency", 10**9) - schedule.delay

    def planning():
        next_cycle = 0
        while True:
            with sh.new_obs:
                while sh.step < next_cycle and not sh.done:
                    sh.new_obs.wait()
                if sh.done:
                    return
                t = sh.step  # plan from the newest observation (step t's)
                hist = _history(sh.seen, frames)
                now = schedule.with_latency(min(max(schedule.latency, math.ceil(max(measured) / dt - 1e-9)), longest))
                given = sh.actions.given(now, t)
            t0 = time.perf_counter()
            plan = planner.replan(hist, t - schedule.delay, given)
            took = time.perf_counter() - t0
            with sh.lock:
                measured.append(took)
                log.planned(took, t, now.latency, sh.taken)
                log.late_entries += sh.actions.land(now, t, plan, sh.taken)
            next_cycle = t + schedule.replan_every

    thread = threading.Thread(target=planning, name="planner", daemon=True)
    thread.start()
    tick = time.perf_counter()
    try:
        for t in range(steps):
            with sh.lock:
                action, planned = sh.actions.take(t)
                log.steps_without_plan += not planned
                sh.taken = t + 1  # a plan landing from now on is too late for step t
            obs, done = _apply(env, action, log)
            with sh.new_obs:
                sh.seen.append(obs)
                sh.step = t + 1
                sh.new_obs.notify_all()
            if done:
                break
            tick += dt
            wait = tick - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            else:
                log.overruns += 1
    finally:
        with sh.new_obs:
            sh.done = True
            sh.new_obs.notify_all()
        thread.join(timeout=10)
    return log
