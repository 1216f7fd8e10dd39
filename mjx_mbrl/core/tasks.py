"""Tasks: rewards as named terms on the observation, their desired-signal profiles, a registry.

The robot computes no reward; a task maps (observation history, action, time) to reward terms, so
a planner can swap the task without touching the robot or the learned model (paper Sec. 5.3).

Registered tasks (v = forward speed in the heading frame, (r, p, y) = roll, pitch, yaw):
  forward     r = -|v - v_des| - 0.001 |y| - 0.01 (r^2 + p^2), v_des ramping 0 -> top_speed over
              ramp_time, then holding (paper Sec. 5.1: 0.66 m/s over 3 s)
  backward    the same with v_des ramping to backward_speed (default -0.3 m/s)
  turn_left   r = -|v - v_des| - w |y' - y'_des| - 0.01 (r^2 + p^2) (paper Sec. 5.3), forward
  turn_right  v_des as above, y'_des = +-yaw_rate deg/s, y' by finite difference of the last two
              observations; the yaw rate enters in deg/s with weight w = yaw_rate_weight (0.001)
  turn_left_heading, turn_right_heading
              r = -|v - v_des| - w_h |wrap(y - y_des(t))| - 0.01 (r^2 + p^2), y_des = +-yaw_rate t:
              track the heading the yaw rate integrates to, in deg with weight w_h = heading_weight.
              (Not the paper's reward: during the trot the per-step yaw rate oscillates with a std
              of ~28 deg/s, so the mean of |y' - y'_des| hardly depends on the mean yaw rate; the
              heading integrates the oscillation away. See docs/RESULTS.md.)
  speed:<v>   forward's reward with a constant v_des = <v> m/s, e.g. speed:0.4

Add your own with `register(name, terms, speed, yaw_rate=None, tracking=False)`; see README.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Optional

import jax.numpy as jnp

from mjx_mbrl.core.errors import ConfigError
from mjx_mbrl.core.obs import RPY, VEL, wrap

if TYPE_CHECKING:
    from mjx_mbrl.core.config import TaskConfig


@dataclass(frozen=True)
class Task:
    name: str
    terms: Callable  # (history (..., H, 18), action, t (s), TaskConfig, dt) -> {term: reward}
    speed: Callable  # (t, TaskConfig) -> desired forward speed (m/s)
    yaw_rate: Optional[Callable] = None  # (t, TaskConfig) -> desired yaw rate (deg/s), if tracked
    # terms are tracking_terms with v_des = speed(t): what the fused plan kernel (plan/fused_plan.py)
    # computes in place of `terms`
    tracking: bool = False


_REGISTRY: dict[str, Task] = {}


def register(name: str, terms: Callable, speed: Callable, yaw_rate: Optional[Callable] = None,
             tracking: bool = False) -> Task:
    """Make a task available by name (to --task, TaskConfig.name and the planner)."""
    if ":" in name:
        raise ValueError(f"task names may not contain ':' (reserved for speed:<v>): {name!r}")
    _REGISTRY[name] = Task(name, terms, speed, yaw_rate, tracking)
    return _REGISTRY[name]


def names() -> list[str]:
    return sorted(_REGISTRY) + ["speed:<v>"]


def get(name: str) -> Task:
    if name.startswith("speed:"):
        try:
            v = float(name.split(":", 1)[1])
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise ConfigError(f"task.name: cannot read a finite speed from {name!r}; use e.g. speed:0.4")
        return Task(name, lambda h, a, t, c, dt: tracking_terms(h, v + 0.0 * t, c.yaw_unit), lambda t, c: v + 0.0 * t,
                    tracking=True)
    if name not in _REGISTRY:
        raise ConfigError(f"task.name: unknown task {name!r}; known: {', '.join(names())}")
    return _REGISTRY[name]


def check_tracking(name: str, what: str) -> None:
    """Refuse in one line, for `what` that computes tracking_terms only, a task that is not a
    tracking one (Task.tracking)."""
    if not get(name).tracking:
        known = [n for n, t in _REGISTRY.items() if t.tracking] + ["speed:<v>"]
        raise ConfigError(f"{what} rewards the tracking tasks only ({', '.join(known)}), not task.name={name!r}")


def ramp(t, top: float, ramp_time: float):
    return top * jnp.clip(t / ramp_time, 0.0, 1.0)


def desired_speed(t, task: TaskConfig):
    """Desired forward speed (m/s) of the configured task at time t (s)."""
    return get(task.name).speed(t, task)


def yaw_rate_deg(history, dt: float, window: int = 1):
    """Yaw rate (deg/s) by finite difference of the newest observation and the one `window`
    control steps before it (yaw wrapped; the history must hold window + 1 observations)."""
    d = history[..., -1, RPY][..., 2] - history[..., -1 - window, RPY][..., 2]
    return jnp.degrees(wrap(d)) / (window * dt)


# the weights of the heading and tilt terms (plan/fused_plan.py computes tracking_terms with them too)
YAW_WEIGHT = 0.001
TILT_WEIGHT = 0.01


def _tilt(obs):
    rpy = obs[..., RPY]
    return -TILT_WEIGHT * (rpy[..., 0] ** 2 + rpy[..., 1] ** 2)


def tracking_terms(history, v_des, yaw_unit: str) -> dict:
    """Speed tracking with the heading held: the forward task's three terms (yaw in `yaw_unit`)."""
    obs = history[..., -1, :]
    yaw = obs[..., RPY][..., 2] * (180.0 / math.pi if yaw_unit == "deg" else 1.0)
    return {"speed": -jnp.abs(obs[..., VEL][..., 0] - v_des), "yaw": -YAW_WEIGHT * jnp.abs(yaw), "tilt": _tilt(obs)}


def turning_terms(history, v_des, yaw_rate_des, weight: float, dt: float, window: int) -> dict:
    obs = history[..., -1, :]
    return {"speed": -jnp.abs(obs[..., VEL][..., 0] - v_des),
            "yaw_rate": -weight * jnp.abs(yaw_rate_deg(history, dt, window) - yaw_rate_des), "tilt": _tilt(obs)}


def heading_terms(history, v_des, yaw_des_deg, weight: float) -> dict:
    obs = history[..., -1, :]
    err = wrap(obs[..., RPY][..., 2] - jnp.radians(yaw_des_deg))
    return {"speed": -jnp.abs(obs[..., VEL][..., 0] - v_des), "heading": -weight * jnp.abs(jnp.degrees(err)),
            "tilt": _tilt(obs)}


def _forward_speed(t, c: TaskConfig):
    return ramp(t, c.top_speed, c.ramp_time)


def _backward_speed(t, c: TaskConfig):
    return ramp(t, c.backward_speed, c.ramp_time)


register("forward", lambda h, a, t, c, dt: tracking_terms(h, _forward_speed(t, c), c.yaw_unit), _forward_speed,
         tracking=True)
register("backward", lambda h, a, t, c, dt: tracking_terms(h, _backward_speed(t, c), c.yaw_unit), _backward_speed,
         tracking=True)
for _name, _sign in (("turn_left", 1.0), ("turn_right", -1.0)):
    register(_name,
             lambda h, a, t, c, dt, s=_sign: turning_terms(h, _forward_speed(t, c), s * c.yaw_rate,
                                                          c.yaw_rate_weight, dt, c.yaw_rate_window),
             _forward_speed, lambda t, c, s=_sign: s * c.yaw_rate + 0.0 * t)
    register(_name + "_heading",
             lambda h, a, t, c, dt, s=_sign: heading_terms(h, _forward_speed(t, c), s * c.yaw_rate * t,
                                                          c.heading_weight),
             _forward_speed, lambda t, c, s=_sign: s * c.yaw_rate + 0.0 * t)


def fall_penalty(task: TaskConfig, dt: float, steps: int):
    """(steps + 1,): the return a fall after k control steps forgoes, scored as if the robot stood
    still for the rest of the episode: -sum_{j=k+1..steps} |v_des(j dt)| dt (the speed term at v = 0).
    Model-free learners that may end an episode by falling need it, or falling early pays: every
    reward here is negative."""
    t = jnp.arange(1, steps + 1) * dt
    per_step = jnp.abs(desired_speed(t, task)) * dt
    tail = jnp.cumsum(per_step[::-1])[::-1]  # tail[k] = sum over steps k+1..steps
    return -jnp.concatenate([tail, jnp.zeros(1)])


def reward(history, action, t, task: TaskConfig, dt: float):
    """Total reward and its named terms. history: (..., H, 18), newest last; t: its time (s)."""
    terms = get(task.name).terms(history, action, t, task, dt)
    return sum(terms.values()), terms
