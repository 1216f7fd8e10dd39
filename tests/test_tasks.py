"""Every registered reward against an independent NumPy implementation of its formula."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.core import tasks
from mjx_mbrl.core.config import ConfigError, TaskConfig

DT = 0.006


def np_ramp(t, top, ramp=3.0):
    return np.where(t < ramp, top * t / ramp, top)


def np_reward(name, hist, t):
    obs, prev = hist[:, -1], hist[:, -2]
    v, roll, pitch, yaw = obs[:, 0], obs[:, 3], obs[:, 4], obs[:, 5]
    tilt = -0.01 * (roll**2 + pitch**2)
    if name in ("forward", "backward") or name.startswith("speed:"):
        v_des = {"forward": np_ramp(t, 0.66), "backward": np_ramp(t, -0.3)}.get(name)
        if v_des is None:
            v_des = float(name.split(":")[1]) * np.ones_like(t)
        return -np.abs(v - v_des) - 0.001 * np.abs(yaw) + tilt
    if name.endswith("_heading"):
        sign = 1.0 if name.startswith("turn_left") else -1.0
        err = (np.degrees(yaw) - sign * 15.0 * t + 180.0) % 360.0 - 180.0
        return -np.abs(v - np_ramp(t, 0.66)) - 0.005 * np.abs(err) + tilt
    dyaw = (yaw - prev[:, 5] + math.pi) % (2 * math.pi) - math.pi
    rate = np.degrees(dyaw) / DT
    rate_des = 15.0 if name == "turn_left" else -15.0
    return -np.abs(v - np_ramp(t, 0.66)) - 0.001 * np.abs(rate - rate_des) + tilt


@pytest.mark.parametrize("name", ["forward", "backward", "turn_left", "turn_right", "turn_left_heading",
                                  "turn_right_heading", "speed:0.4", "speed:-0.2"])
def test_reward_matches_formula(name):
    rng = np.random.default_rng(0)
    hist = rng.normal(size=(256, 4, 18)).astype(np.float32) * 0.3
    hist[:, :, 5] = rng.uniform(-math.pi, math.pi, (256, 4))  # yaw, wrapping included
    hist[:, -1, 5] = hist[:, -2, 5] + rng.normal(size=256) * 0.01
    hist[:, -1, 5] = (hist[:, -1, 5] + math.pi) % (2 * math.pi) - math.pi
    t = rng.uniform(0, 7.5, 256).astype(np.float32)
    total, terms = tasks.reward(jnp.asarray(hist), jnp.zeros((256, 12)), jnp.asarray(t), TaskConfig(name=name), DT)
    np.testing.assert_allclose(np.asarray(total), np_reward(name, hist.astype(np.float64), t), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(sum(terms.values())), np.asarray(total), rtol=1e-6)


def test_speed_profiles():
    v = np.asarray(tasks.desired_speed(jnp.array([0.0, 1.5, 3.0, 5.0, 7.5]), TaskConfig()))
    np.testing.assert_allclose(v, [0.0, 0.33, 0.66, 0.66, 0.66], atol=1e-6)
    v = np.asarray(tasks.desired_speed(jnp.array([0.0, 1.5, 6.0]), TaskConfig(name="backward")))
    np.testing.assert_allclose(v, [0.0, -0.15, -0.3], atol=1e-6)
    assert float(tasks.get("turn_right").yaw_rate(jnp.float32(2.0), TaskConfig())) == -15.0


def test_registering_a_task_and_unknown_names():
    def hop(history, action, t, cfg, dt):
        return {"height": -jnp.abs(history[..., -1, 2] - 0.3)}

    tasks.register("hop_test", hop, lambda t, c: 0.0 * t)
    total, _ = tasks.reward(jnp.zeros((4, 18)).at[-1, 2].set(0.1), jnp.zeros(12), 0.0, TaskConfig(name="hop_test"), DT)
    assert np.isclose(float(total), -0.2)
    with pytest.raises(ConfigError, match="known: .*forward.*turn_left.*speed:<v>"):
        tasks.get("moonwalk")
    with pytest.raises(ConfigError, match="speed:0.4"):
        tasks.get("speed:fast")


def test_yaw_in_degrees_weighs_the_heading_term_as_the_paper_might():
    """task.yaw_unit=deg: the forward reward's -0.001 |yaw| reads yaw in degrees (180/pi heavier)."""
    hist = np.zeros((4, 18), np.float32)
    hist[:, 5] = 0.3
    r = {u: tasks.reward(jnp.asarray(hist), jnp.zeros(12), 5.0, TaskConfig(yaw_unit=u), DT)[1]["yaw"] for u in ("rad", "deg")}
    assert np.isclose(float(r["rad"]), -0.001 * 0.3) and np.isclose(float(r["deg"]), -0.001 * math.degrees(0.3))
    with pytest.raises(ConfigError, match="task.yaw_unit"):
        TaskConfig(yaw_unit="grad").check()


def test_yaw_rate_over_a_gait_cycle_removes_the_gait_oscillation():
    """yaw(t) = w t + A sin(2 pi t / T) (a turn with the trot's sway): over a window of one period
    T the finite difference is exactly w; over one step it swings by ~A 2 pi / T around w."""
    w, a, period = math.radians(15.0), math.radians(3.0), 80
    t = np.arange(period + 40) * DT
    yaw = (w * t + a * np.sin(2 * math.pi * t / (period * DT)) + math.pi) % (2 * math.pi) - math.pi
    hist = np.zeros((t.size, 18), np.float32)
    hist[:, 5] = yaw
    windows = np.stack([hist[k - period: k + 1] for k in range(period, t.size)])  # (N, period + 1, 18)
    long = np.asarray(tasks.yaw_rate_deg(jnp.asarray(windows), DT, period))
    np.testing.assert_allclose(long, 15.0, atol=1e-2)
    short = np.asarray(tasks.yaw_rate_deg(jnp.asarray(windows), DT, 1))
    assert np.ptp(short) > 0.9 * 2 * math.degrees(a) * 2 * math.pi / (period * DT)
    # and the turning reward reads it: at the target rate the yaw-rate term is ~0
    cfg = TaskConfig(name="turn_left", yaw_rate_window=period)
    _, terms = tasks.reward(jnp.asarray(windows), jnp.zeros(12), 5.0, cfg, DT)
    assert np.abs(np.asarray(terms["yaw_rate"])).max() < 1e-4
