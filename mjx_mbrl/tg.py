"""Open-loop trajectory generators in the action space (paper Sec. 4).

Each leg has a phase phi in [0, 2 pi). While phi < phi_stance the leg is in stance:
    e = c_e + a_stance sin(pi phi / phi_stance)
otherwise it lifts:
    e = c_e + a_lift sin(pi (1 + (phi - phi_stance) / (2 pi - phi_stance)))
The TG drives extension only; swing comes from the planner's residuals. Phases advance by the
planner's rates: phi <- phi + omega dt (mod 2 pi).

Action (12,): [swing residual x4, extension residual x4, phase rate x4], leg order fl, bl, fr, br.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from mjx_mbrl.config import RobotConfig, TGConfig

TWO_PI = 2.0 * math.pi
ACTION_DIM = 12


def extension(phase, tg: TGConfig):
    """phase: (..., 4) -> TG extension (..., 4)."""
    ps = tg.stance_phase
    stance = phase < ps
    arg = jnp.where(stance, math.pi * phase / ps, math.pi * (1.0 + (phase - ps) / (TWO_PI - ps)))
    amp = jnp.where(stance, tg.stance_amplitude, tg.lift_amplitude)
    return tg.center_extension + amp * jnp.sin(arg)


def in_stance(phase, tg: TGConfig):
    return phase < tg.stance_phase


def advance(phase, rate, dt: float):
    return jnp.mod(phase + rate * dt, TWO_PI)


def initial_phase(tg: TGConfig):
    return jnp.mod(TWO_PI * jnp.asarray(tg.phase_offsets, jnp.float32), TWO_PI)


def action_bounds(robot: RobotConfig):
    """(low (12,), high (12,)) that keep commands safe."""
    s, e = robot.swing_residual, robot.extension_residual
    low = jnp.array([-s] * 4 + [-e] * 4 + [0.0] * 4, jnp.float32)
    high = jnp.array([s] * 4 + [e] * 4 + [robot.max_phase_rate] * 4, jnp.float32)
    return low, high


def nominal_action(tg: TGConfig):
    """Zero residuals at the nominal phase rate: the TG's in-place stepping gait."""
    return jnp.concatenate([jnp.zeros(8, jnp.float32), jnp.full(4, tg.nominal_rate, jnp.float32)])


def leg_command(phase, action, robot: RobotConfig, tg: TGConfig):
    """Leg-space command for the current phases: (swing (..., 4), extension (..., 4)), clipped."""
    swing = jnp.clip(action[..., 0:4], -robot.swing_limit, robot.swing_limit)
    ext = jnp.clip(extension(phase, tg) + action[..., 4:8], robot.extension_min, robot.extension_max)
    return swing, ext
