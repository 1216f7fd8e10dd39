"""Open-loop trajectory generators in the action space (paper Sec. 4).

Each leg has a phase phi in [0, 2 pi). While phi < phi_stance the leg is in stance:
    e = c_e + a_stance sin(pi phi / phi_stance)
otherwise it lifts:
    e = c_e + a_lift sin(pi (1 + (phi - phi_stance) / (2 pi - phi_stance)))
The TG drives extension only; swing comes from the planner's residuals. Phases advance by the
planner's rates: phi <- phi + omega dt (mod 2 pi).

Action (12,): [swing residual x4, extension residual x4, phase rate x4], leg order fl, bl, fr, br.

Without the TG (the paper's "without TG" ablation; `enabled` False) the planner commands the leg
pose directly, a linear map of the 8 motor positions: swing = a_swing, e = c_e + a_ext, each over
the whole safe leg range, and the phase rates are held at the nominal rate (they drive nothing).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from mjx_mbrl.core.config import RobotConfig, TGConfig
from mjx_mbrl.core.obs import TWO_PI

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


def action_bounds(robot_cfg: RobotConfig):
    """(low (12,), high (12,)) that keep commands safe."""
    s, e = robot_cfg.swing_residual, robot_cfg.extension_residual
    low = jnp.array([-s] * 4 + [-e] * 4 + [0.0] * 4, jnp.float32)
    high = jnp.array([s] * 4 + [e] * 4 + [robot_cfg.max_phase_rate] * 4, jnp.float32)
    return low, high


def direct_bounds(robot_cfg: RobotConfig, tg: TGConfig):
    """Bounds without the TG: the whole safe leg range around c_e; rates fixed at the nominal rate."""
    s, c = robot_cfg.swing_limit, tg.center_extension
    low = jnp.array([-s] * 4 + [robot_cfg.extension_min - c] * 4 + [tg.nominal_rate] * 4, jnp.float32)
    high = jnp.array([s] * 4 + [robot_cfg.extension_max - c] * 4 + [tg.nominal_rate] * 4, jnp.float32)
    return low, high


def bounds(robot_cfg: RobotConfig, tg: TGConfig, enabled):
    """The action bounds with the TG (enabled, may be traced) or without it."""
    (lt, ht), (ld, hd) = action_bounds(robot_cfg), direct_bounds(robot_cfg, tg)
    return jnp.where(enabled, lt, ld), jnp.where(enabled, ht, hd)


def any_bounds(robot_cfg: RobotConfig, tg: TGConfig):
    """The union of both: what the learned model clips its inputs to, whichever variant ran."""
    (lt, ht), (ld, hd) = action_bounds(robot_cfg), direct_bounds(robot_cfg, tg)
    return jnp.minimum(lt, ld), jnp.maximum(ht, hd)


def nominal_action(tg: TGConfig):
    """Zero residuals at the nominal phase rate: the TG's in-place stepping gait."""
    return jnp.concatenate([jnp.zeros(8, jnp.float32), jnp.full(4, tg.nominal_rate, jnp.float32)])


def leg_command(phase, action, robot_cfg: RobotConfig, tg: TGConfig, enabled):
    """Leg-space command for the current phases: (swing (..., 4), extension (..., 4)), clipped.
    Without the TG (enabled False, may be traced) the extension is c_e + residual."""
    swing = jnp.clip(action[..., 0:4], -robot_cfg.swing_limit, robot_cfg.swing_limit)
    base = jnp.where(enabled, extension(phase, tg), tg.center_extension)
    ext = jnp.clip(base + action[..., 4:8], robot_cfg.extension_min, robot_cfg.extension_max)
    return swing, ext
