"""MPC latency semantics on a deterministic toy system with a perfect model."""

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_mbrl import cem, controllers, mpc
from mjx_mbrl.config import CEMConfig, MPCConfig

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
        cfg, CTRL, toy_step, s0, CTRL.planner.init(jnp.zeros((CEM.horizon, 1)), k), steps, jnp.zeros((L, 1)),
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


def test_oracle_planner_walks_the_minitaur_forward():
    """Planning through the true MJX sim at smoke sizes (16 samples, 24 steps, 2 iterations) moves
    the robot forward towards a constant 0.5 m/s target; the open-loop TG alone does not move it.
    Margin stated: at least 0.15 m/s more mean forward speed over the 1.2 s episode, no fall."""
    from mjx_mbrl import loop, tg
    from mjx_mbrl.config import Config, TaskConfig
    from mjx_mbrl.robot import Robot

    cfg = Config.smoke().replace(task=TaskConfig(top_speed=0.5, ramp_time=0.01, episode_time=1.2)).validate()
    robot = Robot(cfg.robot, cfg.tg)
    ctrl = controllers.oracle_controller(cfg, robot)
    ep, res = jax.jit(lambda k: loop.mpc_episode(robot, cfg, ctrl, k, loop.knobs(cfg)))(jax.random.PRNGKey(1))
    tg_ep = jax.jit(lambda k: loop.run_episode(
        robot, robot.reset(jax.random.split(k)[0], True), jnp.tile(tg.nominal_action(cfg.tg), (cfg.episode_steps, 1))))(
        jax.random.PRNGKey(1))
    v_mpc, v_tg = float(ep.obs[1:, 0].mean()), float(tg_ep.obs[1:, 0].mean())
    assert not bool(ep.fell)
    assert v_mpc > v_tg + 0.15, (v_mpc, v_tg)
    # the recorded rewards are the task's on the executed states
    assert res.rewards.shape == (cfg.episode_steps,) and float(res.rewards.max()) <= 0.0
