"""Trajectory generators against the paper's equation, written out here in NumPy."""

import math

import jax.numpy as jnp
import numpy as np

from mjx_mbrl.sim import tg
from mjx_mbrl.core.config import RobotConfig, TGConfig


def reference_extension(phi, c):
    if phi < c.stance_phase:
        return c.center_extension + c.stance_amplitude * math.sin(math.pi * phi / c.stance_phase)
    arg = (1 + (phi - c.stance_phase) / (2 * math.pi - c.stance_phase)) * math.pi
    return c.center_extension + c.lift_amplitude * math.sin(arg)


def test_extension_matches_equation():
    for c in [TGConfig(), TGConfig(stance_phase=4.0, center_extension=0.2, lift_amplitude=0.6)]:
        phi = np.random.default_rng(0).uniform(0, 2 * math.pi, 400)
        got = np.asarray(tg.extension(jnp.asarray(phi, jnp.float32), c))
        want = np.array([reference_extension(p, c) for p in phi])
        np.testing.assert_allclose(got, want, atol=1e-5)


def test_extension_continuous_at_switch_and_wrap():
    for c in [TGConfig(), TGConfig(stance_phase=2.0)]:
        eps = 1e-4
        at = lambda p: float(tg.extension(jnp.float32(p), c))
        assert abs(at(c.stance_phase - eps) - at(c.stance_phase + eps)) < 1e-3
        assert abs(at(2 * math.pi - eps) - at(0.0)) < 1e-3
        # the lift really lifts: extension dips by a_lift at the middle of the lift phase
        mid_lift = c.stance_phase + 0.5 * (2 * math.pi - c.stance_phase)
        assert abs(at(mid_lift) - (c.center_extension - c.lift_amplitude)) < 1e-5


def test_phase_update_wraps():
    phase = jnp.array([0.0, 1.0, 6.0, 6.2])
    rate = jnp.array([1.0, 0.0, 100.0, 2.0])
    got = np.asarray(tg.advance(phase, rate, 0.006))
    np.testing.assert_allclose(got, np.mod(np.asarray(phase) + np.asarray(rate) * 0.006, 2 * math.pi), atol=1e-6)
    assert np.all((got >= 0) & (got < 2 * math.pi))


def test_action_layout_and_safe_bounds():
    r, c = RobotConfig(), TGConfig()
    low, high = tg.action_bounds(r)
    assert low.shape == (tg.ACTION_DIM,)
    # worst-case commands inside the bounds stay inside the leg limits and the motor joint range
    phases = jnp.linspace(0, 2 * math.pi, 64)[:, None] * jnp.ones(4)
    for corner in [low, high, jnp.concatenate([high[:4], low[4:8], high[8:]])]:
        swing, ext = tg.leg_command(phases, jnp.broadcast_to(corner, (64, 12)), r, c, True)
        assert float(jnp.abs(swing).max()) <= r.swing_limit + 1e-6
        assert r.extension_min - 1e-6 <= float(ext.min()) and float(ext.max()) <= r.extension_max + 1e-6
        from mjx_mbrl.sim import legs
        motors = legs.leg_to_motor(swing, ext)
        assert 0.05 < float(motors.min()) and float(motors.max()) < 3.09
