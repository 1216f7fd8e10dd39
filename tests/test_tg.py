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


def test_phases_run_at_the_commanded_frequency_and_stay_in_range():
    """Stepped at 6 ms for 10 s at the TG's nominal rate (2 Hz), every leg enters stance 20 times
    (once a cycle) and each cycle lasts 1/f = 0.5 s to within a step; a leg at rate 0 never moves;
    phases stay in [0, 2 pi) even past large steps (100 rad/s)."""
    c, dt = TGConfig(), 0.006
    steps = int(round(10.0 / dt))
    phase = jnp.array([0.0, 1.0, 3.0, 5.0])
    rate = jnp.array([c.nominal_rate] * 3 + [0.0])
    stance = []
    for _ in range(steps):
        phase = tg.advance(phase, rate, dt)
        stance.append(np.asarray(tg.in_stance(phase, c)))
    stance = np.asarray(stance)
    starts = [np.flatnonzero(np.diff(stance[:, i].astype(int)) == 1) for i in range(4)]
    for i in range(3):
        assert abs(len(starts[i]) - 10.0 * c.frequency) <= 1
        np.testing.assert_allclose(np.diff(starts[i]) * dt, 1.0 / c.frequency, atol=dt + 1e-9)
    assert float(phase[3]) == 5.0 and len(starts[3]) == 0
    big = np.asarray(tg.advance(jnp.array([6.2, 0.0]), jnp.array([100.0, -100.0]), 0.006))
    assert np.all((big >= 0) & (big < 2 * math.pi))
    np.testing.assert_allclose(big, [6.2 + 0.6 - 2 * math.pi, 2 * math.pi - 0.6], atol=1e-5)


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
