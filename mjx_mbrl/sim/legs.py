"""Minitaur leg model: leg space (swing, extension) <-> motor angles, and five-bar kinematics.

Conventions (the MJCF's; see assets/minitaur.xml). In a leg's plane, x points forward and z up.
Each motor angle is the angle of its upper link from the downward vertical, measured away from the
leg axis (motor a towards +x, motor b towards -x), so equal motor angles mean a symmetric leg.

Leg space, with the PyBullet `ConvertFromLegModel` scaling:
    gamma = pi - (pi/4) (e + 1.5)   half-opening of the upper-link pair from the downward axis
    beta  = (pi/4) s                swing of the leg axis, positive = toe forward
    theta_a = gamma + beta,  theta_b = gamma - beta
Positive extension e lengthens the leg (gamma shrinks towards the singular straight leg at
e = 2.5); e = 0.5 puts the upper links horizontal. PyBullet's per-side sign flip is absent here
because motors a and b are defined by geometry (front / back knee), not by left/right naming.

Motor order (the MJCF's actuators): [a_fl, b_fl, a_bl, b_bl, a_fr, b_fr, a_br, b_br].
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from mjx_mbrl.core.obs import wrap

UPPER = 0.112  # upper links (both)
LOWER_SHORT = 0.199  # lower link from the front knee (a) to the ankle
LOWER_LONG = 0.2315  # lower link from the back knee (b) through the ankle to the toe
LEGS = ("fl", "bl", "fr", "br")

_QUARTER_PI = math.pi / 4.0
# Direction of each lower link at the nominal pose (upper links horizontal), from which the MJCF's
# knee angles are measured: atan2(-UPPER, sqrt(LOWER_SHORT^2 - UPPER^2)).
_LOWER_NOMINAL = math.atan2(-UPPER, math.sqrt(LOWER_SHORT**2 - UPPER**2))


def leg_to_motor(swing, extension):
    """swing, extension: (..., 4) -> motor angles (..., 8) in actuator order."""
    gamma = math.pi - _QUARTER_PI * (extension + 1.5)
    beta = _QUARTER_PI * swing
    return jnp.stack([gamma + beta, gamma - beta], axis=-1).reshape(*swing.shape[:-1], 8)


def motor_to_leg(motors):
    """motors: (..., 8) -> (swing (..., 4), extension (..., 4))."""
    pair = motors.reshape(*motors.shape[:-1], 4, 2)
    gamma = 0.5 * (pair[..., 0] + pair[..., 1])
    beta = 0.5 * (pair[..., 0] - pair[..., 1])
    return beta / _QUARTER_PI, (math.pi - gamma) / _QUARTER_PI - 1.5


def five_bar(theta_a, theta_b):
    """Motor angles (...) -> knee_a, knee_b, ankle, toe, each (..., 2) as (x, z) from the hip."""
    knee_a = UPPER * jnp.stack([jnp.sin(theta_a), -jnp.cos(theta_a)], -1)
    knee_b = UPPER * jnp.stack([-jnp.sin(theta_b), -jnp.cos(theta_b)], -1)
    mid = 0.5 * (knee_a + knee_b)
    span = knee_b - knee_a
    half = 0.5 * jnp.linalg.norm(span, axis=-1, keepdims=True)
    u = span / (2.0 * half)
    # The ankle is the circles' intersection on the far side of the knee line from the hip: the
    # knee line runs from the front knee to the back one, so that side is u turned by -90 degrees.
    normal = jnp.stack([-u[..., 1], u[..., 0]], -1)
    ankle = mid + jnp.sqrt(jnp.maximum(LOWER_SHORT**2 - half**2, 0.0)) * normal
    toe = knee_b + (LOWER_LONG / LOWER_SHORT) * (ankle - knee_b)
    return knee_a, knee_b, ankle, toe


def knee_angles(theta_a, theta_b):
    """Knee joint angles (MJCF qpos) that close the loop for the given motor angles."""
    knee_a, knee_b, ankle, _ = five_bar(theta_a, theta_b)
    da, db = ankle - knee_a, ankle - knee_b
    # Absolute link angles from the downward vertical: a's joints turn towards +x, b's towards -x.
    phi_a = jnp.arctan2(da[..., 0], -da[..., 1])
    psi_b = jnp.arctan2(-db[..., 0], -db[..., 1])
    q_a = wrap(phi_a - theta_a - _LOWER_NOMINAL + math.pi / 2)
    q_b = wrap(psi_b - theta_b - _LOWER_NOMINAL + math.pi / 2)
    return q_a, q_b
