"""The host-side asynchronous controller (mjx_mbrl/realtime.py): on a virtual clock it applies
exactly the actions the async scheme prescribes (a fake system and a planner that labels its
plans), and equals the in-graph mpc.episode on the MJX robot; on the wall clock, a planner of
known injected delay lands in time when the latency covers it and is counted late when not."""

import json
import math
import time

import jax
import numpy as np
import pytest

from mjx_mbrl.model import dynamics as D
from mjx_mbrl.learn import loop
from mjx_mbrl.run import realtime, runner
from mjx_mbrl.run.hostenv import MjxMinitaur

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
    log = realtime.run_virtual(env, planner, K, L, 17, frames=4)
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
    realtime.run_virtual(env, planner, K, L, 17, frames=4, delay=D)
    applied = np.asarray(env.applied)[:, 0]
    for c, (t, newest, queue) in zip(range(0, 17, K), planner.calls):
        assert t == c - D and newest == c
        steps = [s for s in range(c - D, c + L) if s < len(applied)]
        want = [applied[s] if s >= 0 else -1.0 for s in steps]
        np.testing.assert_array_equal(queue[: len(steps)], want)
        if c + L < 17:
            assert applied[c + L] == 1000.0 * (t + 1)  # its plan's first entry applies at c + L


def test_drive_on_the_mjx_robot_equals_the_in_graph_episode(smoke_run, capsys):
    """`drive --robot mjx --virtual --seed 5 --run 1` (the checkpoint's second model; the drive plans
    once ahead, then restarts the planner) reports the metrics of the in-graph async MPC episode
    from the same reset key, planner key and model; a run the checkpoint lacks is one line."""
    import jax.numpy as jnp

    from mjx_mbrl.cli import main as cli
    from mjx_mbrl.plan import controllers, mpc
    from mjx_mbrl.sim import tg

    args = ["drive", "--checkpoint", str(smoke_run[0]), "--robot", "mjx", "--virtual", "--seed", "5"]
    assert cli.main(args + ["--run", "1"]) == 0
    row = json.loads(capsys.readouterr().out)
    cfg = runner.trained_config(smoke_run[0])
    _, rs, _ = runner.load_run(smoke_run[0])
    params = jax.tree.map(lambda x: x[1], rs.train.best)
    r = runner.Runner.cached(cfg, 1)
    knobs = loop.knobs(cfg)
    ctrl = controllers.model_controller(cfg, r.model, params, *r.robot.bounds(knobs.use_tg))
    key = jax.random.PRNGKey(5)
    nominal = tg.nominal_action(cfg.tg)

    def episode(key):
        s0 = r.robot.reset(key, knobs.use_tg, knobs.sim)
        res = mpc.episode(cfg.mpc, ctrl, r.robot.step, s0, ctrl.planner.init(jnp.tile(nominal, (cfg.cem.horizon, 1)), key),
                          cfg.episode_steps, jnp.tile(nominal, (cfg.mpc.latency, 1)), knobs.plan, mpc.ASYNC,
                          record=loop._record)
        return loop.episode_metrics(cfg, loop.assemble_episode(s0, res.actions, *res.record))

    want = jax.tree.map(float, jax.jit(episode)(key))
    assert row["clock"] == "virtual" and row["steps"] == cfg.episode_steps and row["late_entries"] == 0
    assert row["return"] == pytest.approx(want["return"], abs=2e-4) and row["fell"] == bool(want["fell"])
    assert row["mean_speed_const"] == pytest.approx(want["mean_speed_const"], abs=2e-4)
    assert cli.main(args + ["--run", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "runs 0..1" in err


@pytest.mark.parametrize("delay", [3])
def test_virtual_clock_on_the_mjx_robot_equals_mpc_episode(cfg, delay):
    """Same model, keys and timing: the host loop's actions equal the in-graph async episode's
    (to float rounding: one jitted step at a time vs a scan of them); with observations 3 steps
    late (the rough simulator's delay, a learner that knows it), both catch each late
    observation up through the same actions (one MPC cycle, mpc.plan_cycle, on both clocks)."""
    model = D.build(cfg)
    params = model.init(jax.random.PRNGKey(3))
    key = jax.random.PRNGKey(11)
    steps = 3 * cfg.mpc.replan_every
    c = cfg.override([f"task.episode_time={steps * cfg.robot.control_dt}", f"model.obs_delay={delay}",
                      f"sim.obs_delay={delay}"]).validate()
    knobs = loop.knobs(c)
    robot = runner.Runner.cached(c, 1).robot
    eps, _ = jax.jit(lambda k: loop.model_episodes(robot, model, c, params, k[None], knobs))(key)
    k_reset, k_plan = jax.random.split(key)
    env = MjxMinitaur(c)
    planner = realtime.Planner(c, model, params, key=k_plan)
    log = realtime.run_virtual(env, planner, c.mpc.replan_every, c.mpc.latency, steps, c.state_frames,
                               options={"key": k_reset}, delay=delay)
    np.testing.assert_allclose(np.asarray(log.actions), np.asarray(eps.actions[0]), atol=1e-4)
    np.testing.assert_allclose(np.asarray(log.obs), np.asarray(eps.obs[0, 1:]), atol=1e-4)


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
    log = realtime.run_realtime(env, planner, 5, latency, 30, frames=4, dt=dt)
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
