"""The host-side asynchronous controller (mjx_mbrl/robots/realtime.py): on a virtual clock it applies
exactly the actions the async scheme prescribes (a fake system and a planner that labels its
plans); the three clocks (the in-graph mpc.episode, the virtual host clock, the wall clock with a
planner delay the latency covers) give the same actions and observations on one schedule, exactly
(a stand-in robot and planner of exact arithmetic); on the MJX robot with the CEM planner the host
clock's first replan interval matches the in-graph episode's to a measured spread; on the wall
clock, a planner of known injected delay lands in time when the latency covers it and is counted
late when not."""

import json
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from mjx_mbrl.model import network
from mjx_mbrl.learn import loop
from mjx_mbrl.plan import cem, controllers, mpc
from mjx_mbrl.plan.mpc import Schedule
from mjx_mbrl.sim import tg
from mjx_mbrl.robots import external, realtime
from mjx_mbrl.run import runner
from mjx_mbrl.robots.hostenv import MjxMinitaur

K, L, H = 4, 2, 10


class FakeEnv:
    """Records what it is given; observations count the steps."""

    def __init__(self):
        self.applied = []

    def reset(self, seed=None, options=None):
        self.applied = []
        return np.zeros(18), {}

    def step(self, action):
        self.applied.append(np.asarray(action))
        return np.full(18, float(len(self.applied))), 0.0, False, False, {}


class LabelPlanner:
    """plan[j] = 1000 (t + 1) + j, all 12 entries alike; sleeps `delay` s; records its inputs."""

    def __init__(self, delay=0.0):
        self.nominal, self.delay, self.calls = np.full(12, -1.0), delay, []

    def replan(self, history, t, queue):
        self.calls.append((t, np.asarray(history)[-1, 0], np.asarray(queue)[:, 0].copy()))
        if self.delay:
            time.sleep(self.delay)
        return np.tile(1000.0 * (t + 1) + np.arange(H)[:, None], (1, 12))


def expected_action(s):
    """The async scheme: the plan made at cycle start t applies from t + L; before the first
    lands, the nominal action."""
    t = ((s - L) // K) * K  # the cycle whose plan covers step s
    return -1.0 if s < L else 1000.0 * (t + 1) + (s - t - L)


def test_virtual_clock_applies_what_the_async_scheme_prescribes():
    env, planner = FakeEnv(), LabelPlanner()
    log = realtime.run_virtual(env, planner, Schedule(K, L), 17, frames=4)
    applied = np.asarray(env.applied)[:, 0]
    np.testing.assert_array_equal(applied, [expected_action(s) for s in range(17)])
    for t, newest, queue in planner.calls:
        assert newest == t  # planned from step t's observation (the t-th step's result)
        np.testing.assert_array_equal(queue, [expected_action(s) for s in range(t, t + L)])
    assert log.plan_start_step == list(range(0, 17, K))


def test_virtual_clock_with_late_observations_predicts_from_the_observed_step():
    """Observations 2 steps late (delay=2): each plan is asked for the state of step t - 2 rolled
    through the actions applied at t - 2 .. t - 1 (the nominal one before the start) and the L
    scheduled ones, and still lands at t + L."""
    D = 2
    env, planner = FakeEnv(), LabelPlanner()
    realtime.run_virtual(env, planner, Schedule(K, L, D), 17, frames=4)
    applied = np.asarray(env.applied)[:, 0]
    for c, (t, newest, queue) in zip(range(0, 17, K), planner.calls):
        assert t == c - D and newest == c
        steps = [s for s in range(c - D, c + L) if s < len(applied)]
        want = [applied[s] if s >= 0 else -1.0 for s in steps]
        np.testing.assert_array_equal(queue[: len(steps)], want)
        if c + L < 17:
            assert applied[c + L] == 1000.0 * (t + 1)  # its plan's first entry applies at c + L


# -- the three clocks on one schedule, exact by construction ---------------------------------------------
#
# A stand-in robot and planner whose arithmetic is exact in float32 (small integers: sums below 128,
# one conditional subtraction), so that every compiled program, the in-graph scan and the host's
# jitted step alike, gives the same bits; the planner's model is the robot's own step, and its plan
# a fixed function of its start state.

CK, CL, CH, STEPS = 5, 3, 12, 20  # replan interval, latency, plan horizon, steps
NOMINAL = np.full(12, 5.0, np.float32)


def wrap(y):
    return jnp.where(y >= 64, y - 64, y)


def counter(x, a):
    """(18,) -> (18,): the stand-in's next true observation, integer-valued in [0, 64)."""
    return wrap(jnp.roll(x, 1) + jnp.concatenate([a, a[:6]]) + 1)


@struct.dataclass
class Counter:
    seen: jax.Array  # (D + 1, 18) true observations of steps t - D .. t, oldest first (the reset's before)
    t: jax.Array


@struct.dataclass
class Start:
    x: jax.Array  # (18,)
    t: jax.Array


def counter_step(s, a):
    return Counter(jnp.concatenate([s.seen[1:], counter(s.seen[-1], a)[None]]), s.t + 1)


def counter_reset(delay):
    """Step 0, with the `delay` steps before it driven by the nominal action (what the schedule
    takes them to be: a late observation is caught up through them)."""
    seen = [jnp.arange(18, dtype=jnp.float32) % 7]
    for _ in range(delay):
        seen.append(counter(seen[-1], jnp.asarray(NOMINAL)))
    return Counter(jnp.stack(seen), jnp.zeros((), jnp.int32))


def fixed_plan(x, t):
    """(CH, 12): the plan from a start state, in numpy or JAX alike."""
    return x[:12] + t + np.arange(CH, dtype=np.float32)[:, None]  # < 64 + 20 + 12 + CH < 128


@struct.dataclass
class Plan:
    mean: jax.Array  # (CH, 12), as cem.CEMResult's


class FixedPlanner:
    """A planner (cem.CEM's interface) through the robot's own step, whose plan is fixed_plan of
    its start state."""

    def step(self, s, a):
        return Start(counter(s.x, a), s.t + 1)

    def reward(self, s, a):
        return s.x[0]

    def plan(self, ps, start, knobs):
        return ps, Plan(wrap(fixed_plan(start.x, start.t.astype(jnp.float32))))

    def warm_start(self, ps, shift, horizon):
        return ps


KNOBS = cem.Knobs(gamma=jnp.float32(0), horizon=jnp.int32(CH), iterations=jnp.int32(1))


class CounterEnv:
    """The stand-in robot on the host (gymnasium's reset / step), observed `delay` steps late."""

    def __init__(self, delay):
        self.delay, self._step = delay, jax.jit(counter_step)

    def reset(self, seed=None, options=None):
        self.s = counter_reset(self.delay)
        return np.asarray(self.s.seen[0]), {}

    def step(self, action):
        self.s = self._step(self.s, jnp.asarray(action, jnp.float32))
        return np.asarray(self.s.seen[0]), 0.0, False, False, {}


class HostFixedPlanner:
    """realtime.Planner's replan (mpc.plan_cycle, async, from the newest observation of step t)
    over FixedPlanner; sleeps `sleep` s per plan."""

    nominal, max_latency = NOMINAL, CH - CK

    def __init__(self, delay, sleep=0.0):
        self.sleep = sleep
        self._replan = jax.jit(lambda h, t, q: mpc.plan_cycle(FixedPlanner(), jnp.zeros(()), Start(h[-1], t), q[:delay],
                                                              q[delay:], KNOBS, mpc.ASYNC, CK)[1])

    def replan(self, history, t, queue):
        plan = np.asarray(self._replan(jnp.asarray(history), jnp.int32(t), jnp.asarray(queue, jnp.float32)))
        time.sleep(self.sleep)
        return plan


def reference(delay):
    """The async schedule from its definition, op by op outside any graph: with an exact model, the plan started at
    t is fixed_plan of the true state at t + L, and sets the actions from t + L on; before the
    first lands (and before step 0), the nominal action. Returns (actions (STEPS, 12), observations
    (STEPS, 18): the true state `delay` steps before the step's end)."""
    x = {-delay: np.arange(18, dtype=np.float32) % 7}  # true states by step
    acts, plans = [], {}
    for s in range(-delay, STEPS):
        if s >= CL and (s - CL) % CK == 0:
            plans[s] = np.asarray(wrap(fixed_plan(x[s], np.float32(s))))
        lands = max((p for p in plans if p <= s), default=None)
        a = NOMINAL if lands is None else plans[lands][s - lands]
        acts.append(a)
        x[s + 1] = np.asarray(counter(jnp.asarray(x[s]), jnp.asarray(a)))
    return np.stack(acts[delay:]), np.stack([x[s + 1 - delay] for s in range(STEPS)])


@pytest.mark.equality
@pytest.mark.parametrize("delay", [0, 3])
def test_three_clocks_give_the_same_actions_and_observations_on_one_schedule(delay):
    """The in-graph episode (mpc.episode, async), the virtual host clock and the wall clock (a plan
    delay of 0.3 control steps, a latency of 3 covering it) on Schedule(5, 3, delay): the same
    actions and observations, bit for bit, and those of the schedule's definition (`reference`)."""
    schedule = Schedule(CK, CL, delay)
    ctrl = mpc.Controller(observe=lambda s: Start(s.seen[0], s.t - delay), planner=FixedPlanner(), delay=delay)
    graph = jax.jit(lambda: mpc.episode(schedule, ctrl, counter_step, counter_reset(delay), jnp.zeros(()), STEPS,
                                        jnp.tile(NOMINAL, (delay + CL, 1)), KNOBS, mpc.ASYNC,
                                        record=lambda s, a: s.seen[0]))()
    want_actions, want_obs = reference(delay)
    np.testing.assert_array_equal(np.asarray(graph.actions), want_actions)
    np.testing.assert_array_equal(np.asarray(graph.record), want_obs)

    virtual = realtime.run_virtual(CounterEnv(delay), HostFixedPlanner(delay), schedule, STEPS, frames=2)
    np.testing.assert_array_equal(np.asarray(virtual.actions), want_actions)
    np.testing.assert_array_equal(np.asarray(virtual.obs), want_obs)

    dt, planner = 0.04, HostFixedPlanner(delay, sleep=0.3 * 0.04)
    planner.replan(np.zeros((2, 18), np.float32), 0, np.zeros((delay + CL, 12)))  # compiled before the clock starts
    env = CounterEnv(delay)
    env.dt = dt  # the wall clock's control step
    wall = realtime.run_realtime(env, planner, schedule, STEPS, frames=2)
    assert (wall.late_entries, wall.steps_without_plan, set(wall.plan_latency_steps)) == (0, 0, {CL}), wall.summary()
    np.testing.assert_array_equal(np.asarray(wall.actions), want_actions)
    np.testing.assert_array_equal(np.asarray(wall.obs), want_obs)


# -- the MJX robot and the CEM planner: the first replan interval -------------------------------------
#
# Over one replan interval both clocks execute the nominal queue, then the first plan, made from the
# same reset state by different compiled programs (one jitted plan_cycle on the host, the episode's
# scan in the graph): they differ by rounding only, before the closed loop can amplify it (from the
# second plan on, the start states differ and so do the gaits). The rest of the schedule is the
# exact test's above.

TOL = 1e-4  # 35x the largest difference measured below (2.9e-6) on three instruction sets


def in_graph_episode(cfg, model, params, k_reset, k_plan):
    """The in-graph async MPC episode (mpc.episode, as loop.mpc_episode runs it) from a reset with
    `k_reset` and a planner started with `k_plan`: (actions (T, 12), observations (T + 1, 18))."""
    r = runner.Runner.cached(cfg, 1)
    knobs = loop.knobs(cfg)
    ctrl = controllers.model_controller(cfg, model, params, *r.robot.bounds(knobs.use_tg))
    nominal = tg.nominal_action(cfg.tg)
    schedule = Schedule.of(cfg.mpc, ctrl.delay)

    def episode(k_reset, k_plan):
        s0 = r.robot.reset(k_reset, knobs.use_tg, knobs.sim)
        res = mpc.episode(schedule, ctrl, r.robot.step, s0, ctrl.planner.init(jnp.tile(nominal, (cfg.cem.horizon, 1)), k_plan),
                          cfg.episode_steps, jnp.tile(nominal, (len(schedule.seeded()), 1)), knobs.plan, mpc.ASYNC,
                          record=loop.frame)
        return res.actions, jnp.concatenate([s0.obs[None], res.record.obs])

    return jax.tree.map(np.asarray, jax.jit(episode)(k_reset, k_plan))


class Recording:
    """An env that keeps every action it is given and observation it returns."""

    def __init__(self, env):
        self.env, self.actions, self.obs = env, [], []

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.obs = [np.asarray(obs)]
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.actions.append(np.asarray(action))
        self.obs.append(np.asarray(out[0]))
        return out


@pytest.mark.equality
def test_drive_on_the_mjx_robot_is_the_in_graph_episode_over_its_first_replan_interval(smoke_run, capsys):
    """`drive --robot mjx --virtual --seed 5 --run 1` (the checkpoint's second model; the drive plans
    once ahead, then restarts the planner) reports the episode of external.drive on that model
    (the same computation: equal metrics), whose first replan interval (12 steps: the nominal
    queue, then the first plan) is the in-graph async episode's from the same reset key, planner
    key and model to TOL. Measured max |difference| over the interval, default (AVX-512) / AVX2 /
    SSE4.2 (XLA_FLAGS=--xla_cpu_max_isa): actions 0 / 0 / 0, observations 6.0e-7 / 6.0e-7 / 0. A
    run the checkpoint lacks is one line."""
    from mjx_mbrl.cli import main as cli

    args = ["drive", "--checkpoint", str(smoke_run[0]), "--robot", "mjx", "--virtual", "--seed", "5"]
    assert cli.main(args + ["--run", "1"]) == 0
    row = json.loads(capsys.readouterr().out)
    cfg = runner.trained_config(smoke_run[0])
    _, rs, _ = runner.load_run(smoke_run[0])
    params = jax.tree.map(lambda x: x[1], rs.train.best)
    env = Recording(MjxMinitaur(cfg))
    direct = external.drive(cfg, env, params, False, 5)
    metrics = ("return", "mean_speed_const", "fell", "steps", "plans", "late_entries", "steps_without_plan")
    assert row["clock"] == "virtual" and row["steps"] == cfg.episode_steps and row["late_entries"] == 0
    assert {k: row[k] for k in metrics} == {k: direct[k] for k in metrics}

    K, key = cfg.mpc.replan_every, jax.random.PRNGKey(5)  # drive's reset and planner key from --seed
    actions, obs = in_graph_episode(cfg, runner.Runner.cached(cfg, 1).model, params, key, key)
    np.testing.assert_array_equal(env.obs[0], obs[0])  # the same reset
    np.testing.assert_allclose(np.asarray(env.actions[:K]), actions[:K], atol=TOL)
    np.testing.assert_allclose(np.asarray(env.obs[1: K + 1]), obs[1: K + 1], atol=TOL)
    assert cli.main(args + ["--run", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "runs 0..1" in err


@pytest.mark.equality
@pytest.mark.parametrize("delay", [3])
def test_virtual_clock_on_the_mjx_robot_is_mpc_episode_over_its_first_replan_interval(cfg, delay):
    """Same model, keys and timing, observations 3 steps late (the rough simulator's delay, a
    learner that knows it): over the first replan interval the host clock's actions and
    observations are the in-graph async episode's to TOL (the first plan caught up through the same
    nominal actions on both clocks). Measured max |difference|, default (AVX-512) / AVX2 / SSE4.2
    (XLA_FLAGS=--xla_cpu_max_isa): actions 2.9e-6 / 2.9e-6 / 0, observations 2.4e-7 / 2.4e-7 /
    1.2e-7."""
    model = network.build(cfg)
    params = model.init(jax.random.PRNGKey(3))
    key = jax.random.PRNGKey(11)
    steps = 3 * cfg.mpc.replan_every
    c = cfg.override([f"task.episode_time={steps * cfg.robot.control_dt}", f"model.obs_delay={delay}",
                      f"sim.obs_delay={delay}"]).validate()
    knobs = loop.knobs(c)
    robot = runner.Runner.cached(c, 1).robot
    eps, _ = jax.jit(lambda k: loop.model_episodes(robot, model, c, params, k[None], knobs))(key)
    k_reset, k_plan = loop.mpc_keys(key)
    planner = realtime.Planner(c, model, params, key=k_plan)
    log = realtime.run_virtual(MjxMinitaur(c), planner, planner.schedule, steps, c.state_frames,
                               options={"key": k_reset})
    K = c.mpc.replan_every
    np.testing.assert_allclose(np.asarray(log.actions[:K]), np.asarray(eps.actions[0, :K]), atol=TOL)
    np.testing.assert_allclose(np.asarray(log.obs[:K]), np.asarray(eps.obs[0, 1: K + 1]), atol=TOL)


def replay(log, nominal, latency, steps, horizon=H):
    """The actions the control thread must have applied, rebuilt from the log alone: plan p,
    made from step t_p's observation for latency L_p and landed before step n_p's action was read,
    sets the entries t_p + L_p + j >= n_p (the earlier ones are late); a step no plan reached
    repeats the newest scheduled action before it."""
    schedule = {s: nominal for s in range(latency)}
    plans = sorted(zip(log.plan_landed_step, log.plan_start_step, log.plan_latency_steps), key=lambda p: p[0])
    late, applied, repeats = 0, [], 0
    for step in range(steps):
        while plans and plans[0][0] <= step:
            n, t, L = plans.pop(0)
            for j in range(horizon):
                if t + L + j < n:
                    late += 1
                else:
                    schedule[t + L + j] = 1000.0 * (t + 1) + j
        if step not in schedule:
            repeats += 1
        applied.append(schedule[max(s for s in schedule if s <= step)])
    for n, t, L in plans:  # landed after the last step
        late += sum(t + L + j < n for j in range(horizon))
    return np.asarray(applied), late, repeats


@pytest.mark.parametrize("delay_steps, latency, late", [(1.0, 3, False), (4.0, 2, True), (7.0, 2, True)])
def test_wall_clock_with_an_injected_planner_delay(delay_steps, latency, late):
    """Whatever the machine's timing, the applied actions, the late entries and the steps without
    a plan are those the logged plan landings imply (replay); a planner that keeps up lands every
    plan in time; a slow one is counted late, then planned for with its measured latency, which
    is clamped where a longer one would leave the plan nothing to do (max_latency)."""
    dt = 0.05
    env, planner = FakeEnv(), LabelPlanner(delay=delay_steps * dt)
    planner.max_latency = 6
    env.dt = dt  # the wall clock's control step
    log = realtime.run_realtime(env, planner, Schedule(5, latency), 30, frames=4)
    assert len(env.applied) == 30
    applied, n_late, repeats = replay(log, -1.0, latency, 30)
    np.testing.assert_array_equal(np.asarray(env.applied)[:, 0], applied)
    assert (log.late_entries, log.steps_without_plan) == (n_late, repeats)
    assert log.summary()["plans"] == len(log.plan_latency_s)
    if not late:
        assert log.late_entries == 0 and log.steps_without_plan == 0
    else:
        assert log.late_entries > 0
        assert min(6, math.ceil(delay_steps)) <= max(log.plan_latency_steps[1:]) <= 6
