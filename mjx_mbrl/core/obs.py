"""The 18-D observation the whole package shares: the robot writes it, the tasks reward it, the
dynamics model predicts it, plots and benchmarks read it, always by these names.

    [0:3]   base linear velocity (m/s) in the heading frame: forward, left, up
    [3:6]   roll, pitch, yaw (rad)
    [6:14]  motor angles (rad), legs fl, bl, fr, br, motors a then b of each leg
    [14:18] trajectory-generator phases (rad, in [0, 2 pi)), same leg order
"""

import math

import jax.numpy as jnp


DIM = 18
VEL = slice(0, 3)
RPY = slice(3, 6)
YAW = 5
MOTORS = slice(6, 14)
PHASES = slice(14, 18)
PHYSICAL = slice(0, 14)  # all but the phases: what the dynamics model predicts (as deltas)

TWO_PI = 2.0 * math.pi  # the phases' range; angles wrap by it


def wrap(x):
    """Angles (rad) into [-pi, pi)."""
    return jnp.mod(x + math.pi, TWO_PI) - math.pi


def history_at(obs, t, history: int):
    """obs: (T + 1, D), t: () -> (history, D) observations t - history + 1 .. t, clamped at 0."""
    idx = jnp.maximum(t - history + 1 + jnp.arange(history), 0)
    return obs[idx]
