"""The forward task's reward against the paper's formula in NumPy."""

import jax.numpy as jnp
import numpy as np

from mjx_mbrl import tasks
from mjx_mbrl.config import TaskConfig


def test_forward_reward_matches_formula():
    rng = np.random.default_rng(0)
    task = TaskConfig()
    hist = rng.normal(size=(64, 4, 18)).astype(np.float32)
    t = rng.uniform(0, 7.5, 64).astype(np.float32)
    total, terms = tasks.reward(jnp.asarray(hist), jnp.zeros((64, 12)), jnp.asarray(t), task)
    obs = hist[:, -1]
    v_des = np.where(t < 3.0, 0.66 * t / 3.0, 0.66)
    want = -np.abs(obs[:, 0] - v_des) - 0.001 * np.abs(obs[:, 5]) - 0.01 * (obs[:, 3] ** 2 + obs[:, 4] ** 2)
    np.testing.assert_allclose(np.asarray(total), want, rtol=1e-5, atol=1e-6)
    assert set(terms) == {"speed", "yaw", "tilt"}


def test_speed_profile():
    task = TaskConfig()
    v = np.asarray(tasks.desired_speed(jnp.array([0.0, 1.5, 3.0, 5.0, 7.5]), task))
    np.testing.assert_allclose(v, [0.0, 0.33, 0.66, 0.66, 0.66], atol=1e-6)
