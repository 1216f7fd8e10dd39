"""MPC latency semantics on a deterministic toy system with a perfect model, and the oracle planner
(the true MJX sim as its model) on the Minitaur."""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_mbrl.plan import cem, mpc
from mjx_mbrl.core.config import CEMConfig, MPCConfig
from mjx_mbrl.core.metrics import episode_metrics

DT = 0.05


@struct.dataclass
class Toy:
    x: jax.Array  # (position, velocity) of a double integrator
    t: jax.Array


def toy_step(s, a):
    p, v = s.x
    return Toy(jnp.stack([p + DT * v, v + DT * a[0]]), s.t + 1)


def toy_reward(s, a):
    return -(s.x[0] - 1.0) ** 2 - 0.01 * s.x[1] ** 2 - 0.001 * a[0] ** 2


CEM = CEMConfig(iterations=4, population=64, elites=8, horizon=30, gamma=0.5, init_std=0.5)
CTRL = mpc.Controller(observe=lambda s: s, planner=cem.CEM(CEM, toy_step, toy_reward, jnp.full(1, -4.0), jnp.full(1, 4.0)))
K, L, T = 10, 6, 120


def run(mode, steps=T):
    cfg = MPCConfig(mode=mode, replan_every=K, latency=L)
    s0 = Toy(jnp.zeros(2), jnp.zeros((), jnp.int32))  # at rest: zero actions keep it there
    return jax.jit(lambda k: mpc.episode(
        mpc.Schedule.of(cfg), CTRL, toy_step, s0, CTRL.planner.init(jnp.zeros((CEM.horizon, 1)), k), steps, jnp.zeros((L, 1)),
        cem.knobs(CEM), mpc.mode_index(mode), record=lambda s, a: s.x))(jax.random.PRNGKey(0))


def test_async_with_a_perfect_model_is_ideal_shifted_by_the_latency():
    ideal, asyn = run("ideal"), run("async", T + L)
    np.testing.assert_array_equal(np.asarray(asyn.actions[:L]), 0.0)  # the initial queue
    np.testing.assert_allclose(np.asarray(asyn.actions[L:]), np.asarray(ideal.actions), atol=1e-6)
    np.testing.assert_allclose(np.asarray(asyn.record[L:]), np.asarray(ideal.record), atol=1e-6)


def test_sync_is_worse_when_the_state_moves_during_the_latency():
    ideal, sync, asyn = run("ideal"), run("sync"), run("async")
    r_ideal, r_sync, r_async = (float(jnp.sum(r.rewards)) for r in (ideal, sync, asyn))
    # the state moves during the latency (the double integrator's velocity is far from zero)
    assert np.abs(np.asarray(sync.record[:, 1])).max() > 0.5
    assert r_async > r_sync + 0.1 * abs(r_sync)  # measurably: by more than 10 %
    assert r_ideal >= r_async - 1e-6


@struct.dataclass
class Late:
    """The toy system seen through an observation `D` steps late."""

    now: Toy
    seen: jax.Array  # (D + 1, 2) the states of steps t - D .. t, oldest first (the reset's before)


def late_step(s, a):
    new = toy_step(s.now, a)
    return Late(new, jnp.concatenate([s.seen[1:], new.x[None]]))


def run_late(delay, catch_up):
    """Async control of the toy system whose observation shows step t - delay; with catch_up the
    controller knows it (Controller.delay) and rolls the observation forward through the actions
    executed since; without, it plans as if the observation were current."""
    cfg = MPCConfig(mode="async", replan_every=K, latency=L)
    d = delay if catch_up else 0
    ctrl = CTRL.replace(observe=lambda s: Toy(s.seen[0], s.now.t - d), delay=d)
    s0 = Late(Toy(jnp.zeros(2), jnp.zeros((), jnp.int32)), jnp.zeros((delay + 1, 2)))
    return jax.jit(lambda k: mpc.episode(
        mpc.Schedule.of(cfg, d), ctrl, late_step, s0, CTRL.planner.init(jnp.zeros((CEM.horizon, 1)), k), T, jnp.zeros((d + L, 1)),
        cem.knobs(CEM), mpc.mode_index("async"), record=lambda s, a: s.now.x))(jax.random.PRNGKey(0))


def test_a_late_observation_caught_up_through_the_executed_actions_is_the_current_one():
    """With a perfect model, catching a 3-step-late observation up through the 3 actions executed
    since gives the plans of a current observation: the same actions and states as run("async");
    planning from the late observation as if it were current does measurably worse."""
    ref, late, naive = run("async"), run_late(3, True), run_late(3, False)
    np.testing.assert_allclose(np.asarray(late.actions), np.asarray(ref.actions), atol=1e-5)
    np.testing.assert_allclose(np.asarray(late.record), np.asarray(ref.record), atol=1e-5)
    cost = lambda r: float(jnp.sum((r.record[:, 0] - 1.0) ** 2))
    assert cost(naive) > 1.1 * cost(ref), (cost(naive), cost(ref))


TASKS = ("forward", "backward", "turn_left", "turn_right")


def test_oracle_planner_on_the_minitaur_follows_each_task_and_async_pays():
    """Planning through the true MJX sim (smoke planner: 16 samples, 24 steps, 2 iterations; the
    paper's 10-step latency; 0.6 s episodes), one graph for five episodes (the task a traced
    switch over the registered rewards, the MPC mode a knob), key 0:
    - forward (async) walks forward, faster than the open-loop TG by > 0.1 m/s (0.17-0.30 m/s
      over keys 0-3, TG ~0);
    - backward goes backward (< -0.15 m/s; -0.21..-0.26 over keys 0-3);
    - turn_left turns left and turn_right right (10x the yaw-rate weight, a 20-step window):
      mean yaw rate > 2 and < -2 deg/s (+6.1..+9.7 and -3.0..-8.0 over keys 0-3);
    - on the Minitaur itself, async beats sync on the forward task's return: by 0.013-0.070
      over keys 0-3 (0.070 at key 0); asserted > 0.01; no episode falls."""
    from mjx_mbrl.core import tasks
    from mjx_mbrl.core.config import Config, TaskConfig
    from mjx_mbrl.learn import loop
    from mjx_mbrl.sim import tg
    from mjx_mbrl.sim.robot import Robot

    task = TaskConfig(top_speed=0.5, ramp_time=0.01, episode_time=0.6, yaw_rate_weight=0.01, yaw_rate_window=20)
    cfg = Config.smoke().replace(task=task, mpc=MPCConfig(replan_every=12, latency=10)).validate()
    robot, dt = Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames), cfg.robot.control_dt
    nominal = tg.nominal_action(cfg.tg)

    def episode(key, which, mode):
        def reward(s, a):
            return jax.lax.switch(which, [lambda n=n: sum(tasks.get(n).terms(s.history, a, s.t * dt, cfg.task, dt).values())
                                          for n in TASKS])
        ctrl = mpc.Controller(observe=lambda s: s, planner=cem.CEM(cfg.cem, robot.step, reward, robot.action_low,
                                                                   robot.action_high))
        ep, _ = loop.mpc_episode(robot, cfg, ctrl, key, loop.knobs(cfg).replace(mode=mode))
        return episode_metrics(cfg, ep)

    which = jnp.array([0, 0, 1, 2, 3])
    modes = jnp.array([mpc.ASYNC, mpc.mode_index("sync"), mpc.ASYNC, mpc.ASYNC, mpc.ASYNC])
    m = jax.tree.map(np.asarray, jax.jit(jax.vmap(episode, in_axes=(None, 0, 0)))(jax.random.PRNGKey(0), which, modes))
    tg_ep = jax.jit(lambda k: loop.run_episode(robot, robot.reset(jax.random.split(k)[0], True),
                                               jnp.tile(nominal, (cfg.episode_steps, 1))))(jax.random.PRNGKey(0))
    v, yaw_rate = m["mean_speed"], m["mean_yaw_rate_const"]
    assert not m["fell"].any(), m["fell"]
    assert v[0] > float(tg_ep.obs[1:, 0].mean()) + 0.1, v
    assert v[2] < -0.15, v
    assert yaw_rate[3] > 2.0 and yaw_rate[4] < -2.0, yaw_rate
    # returns on the forward task, the one both modes planned for (the rows' return is cfg.task's)
    assert m["return"][0] > m["return"][1] + 0.01, m["return"]
