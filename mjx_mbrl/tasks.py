"""Tasks: rewards as named terms on the observation, and their desired-signal profiles.

The robot computes no reward; a task maps (observation history, action, time) to reward terms, so
a planner can swap the task without touching the robot or the learned model.

forward (paper Sec. 5.1): r = -|v - v_des| - 0.001 |yaw| - 0.01 (roll^2 + pitch^2), with v the
forward speed and v_des ramping linearly from 0 to 0.66 m/s over 3 s, then holding.
"""

from __future__ import annotations

import jax.numpy as jnp

from mjx_mbrl.config import TaskConfig
from mjx_mbrl.robot import RPY, VEL


def desired_speed(t, task: TaskConfig):
    """Desired forward speed (m/s) at time t (s)."""
    return task.top_speed * jnp.clip(t / task.ramp_time, 0.0, 1.0)


def forward_terms(history, action, t, task: TaskConfig) -> dict:
    """history: (..., H, 18), the newest observation last; t: time (s) of that observation."""
    del action
    obs = history[..., -1, :]
    v = obs[..., VEL][..., 0]
    rpy = obs[..., RPY]
    return {
        "speed": -jnp.abs(v - desired_speed(t, task)),
        "yaw": -0.001 * jnp.abs(rpy[..., 2]),
        "tilt": -0.01 * (rpy[..., 0] ** 2 + rpy[..., 1] ** 2),
    }


TASKS = {"forward": forward_terms}


def reward(history, action, t, task: TaskConfig):
    """Total reward and its named terms."""
    terms = TASKS[task.name](history, action, t, task)
    return sum(terms.values()), terms
