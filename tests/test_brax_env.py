"""The Brax environment against the project's own episode code, the fall penalty against a direct
sum, and the env contract through Brax's training wrappers (episode end, fall, auto-reset)."""

import copy
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.learn import loop
from mjx_mbrl.core import tasks
from mjx_mbrl.sim import tg
from mjx_mbrl.baselines.brax_env import MinitaurEnv
from mjx_mbrl.core.config import TaskConfig
from mjx_mbrl.core.metrics import episode_metrics


def _scan_env(env, state, us):
    def f(s, u):
        s = env.step(s, u)
        return s, (s.obs, s.reward, s.done, s.metrics)
    return jax.lax.scan(f, state, us)


@pytest.fixture(scope="module")
def env(robot, cfg):
    return MinitaurEnv(cfg, robot)


@pytest.mark.parametrize("use_tg", [True, False])
def test_env_matches_the_projects_episode_code(robot, cfg, use_tg):
    """Same key and actions: the env's observations and summed rewards equal run_episode's
    observations and episode_metrics' return (the project's own reward path)."""
    cfg = cfg.replace(tg=dataclasses.replace(cfg.tg, enabled=use_tg))
    env = MinitaurEnv(cfg, robot)
    assert env.action_size == (12 if use_tg else 8) and env.observation_size == 4 * 18 + 1
    key = jax.random.PRNGKey(11)
    us = jax.random.uniform(jax.random.PRNGKey(5), (cfg.episode_steps, env.action_size), minval=-1.0, maxval=1.0)
    # the project's path: the same affine map onto the robot's bounds, written out here
    low, high = (np.asarray(b) for b in robot.bounds(use_tg))
    full = np.asarray(us) if use_tg else np.concatenate([np.asarray(us), np.zeros((us.shape[0], 4))], 1)
    actions = low + (full + 1.0) / 2.0 * (high - low)
    if not use_tg:
        np.testing.assert_allclose(actions[:, 8:], cfg.tg.nominal_rate, rtol=1e-6)  # rates fixed
    both = jax.jit(lambda u, a: (_scan_env(env, env.reset(key), u)[1],  # one compile for the two paths
                                 loop.run_episode(robot, robot.reset(key, use_tg), a)))
    (obs, rew, done, metrics), ep = both(us, jnp.asarray(actions, jnp.float32))
    m = episode_metrics(cfg, ep)
    assert not bool(ep.fell) and not np.any(np.asarray(done))
    np.testing.assert_allclose(np.asarray(obs)[:, -19:-1], np.asarray(ep.obs[1:]), atol=2e-4)
    np.testing.assert_allclose(np.asarray(obs)[:, -1], cfg.robot.control_dt * np.arange(1, cfg.episode_steps + 1),
                               rtol=1e-5)
    np.testing.assert_allclose(float(rew.sum()), float(m["return"]), rtol=1e-4)
    np.testing.assert_allclose(float(metrics["task_return"].sum()), float(m["return"]), rtol=1e-4)


def test_fall_penalty_is_standing_still_for_the_rest():
    """Against a direct float64 sum of -|v_des| dt over the remaining steps (forward ramp)."""
    task = TaskConfig(episode_time=4.0)
    dt, steps = 0.006, 667
    p = np.asarray(tasks.fall_penalty(task, dt, steps))
    assert p.shape == (steps + 1,) and p[-1] == 0.0
    for k in (0, 1, 300, 500, 666):
        ref = -sum(min(j * dt / task.ramp_time, 1.0) * task.top_speed * dt for j in range(k + 1, steps + 1))
        assert math.isclose(p[k], ref, rel_tol=1e-5, abs_tol=1e-7)


def test_fall_ends_the_episode_with_the_penalty_and_auto_resets(robot, cfg):
    from brax.envs.wrappers import training

    # a fall height above the standing base: the robot "falls" on its first step
    cfg = cfg.replace(robot=dataclasses.replace(cfg.robot, fall_height=1.0))
    falling = copy.copy(robot)
    falling.robot_cfg = cfg.robot
    env = MinitaurEnv(cfg, falling)
    wrapped = training.wrap(env, episode_length=cfg.episode_steps)
    s0 = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    s1 = jax.jit(wrapped.step)(s0, jnp.zeros((2, 12)))
    # the step's done, reward and metrics survive the auto-reset; its observation does not
    assert np.all(np.asarray(s1.done) == 1.0) and np.all(np.asarray(s1.metrics["fell"]) == 1.0)
    penalty = np.asarray(tasks.fall_penalty(cfg.task, cfg.robot.control_dt, cfg.episode_steps))[1]
    assert penalty < 0
    np.testing.assert_allclose(np.asarray(s1.reward), np.asarray(s1.metrics["task_return"]) + penalty, rtol=1e-5)
    assert np.all(np.asarray(s1.info["truncation"]) == 0.0)
    np.testing.assert_array_equal(np.asarray(s1.obs), np.asarray(s0.obs))  # reset to where it began
    assert not np.asarray(s1.pipeline_state.done).any()


def test_episode_end_and_auto_reset_through_brax_wrappers(env, cfg):
    from brax.envs.wrappers import training

    T = cfg.episode_steps
    wrapped = training.wrap(env, episode_length=T)
    keys = jax.random.split(jax.random.PRNGKey(2), 3)
    s0 = jax.jit(wrapped.reset)(keys)
    assert s0.obs.shape == (3, env.observation_size)
    u = jnp.tile(jnp.asarray(_nominal_u(env)), (T + 1, 3, 1))
    _, (obs, _, done, _) = jax.jit(lambda s, u: _scan_env(wrapped, s, u))(s0, u)
    done = np.asarray(done)
    assert not done[: T - 1].any() and done[T - 1].all()  # the episode ends after T steps...
    np.testing.assert_array_equal(np.asarray(obs[T - 1]), np.asarray(s0.obs))  # ...and restarts where it began
    assert not done[T].any() and np.allclose(np.asarray(obs[T])[:, -1], cfg.robot.control_dt)


def _nominal_u(env):
    """The TG's nominal action in the env's [-1, 1] coordinates."""
    low, high = (np.asarray(b) for b in env.robot.bounds(True))
    return 2.0 * (np.asarray(tg.nominal_action(env.cfg.tg)) - low) / (high - low) - 1.0
