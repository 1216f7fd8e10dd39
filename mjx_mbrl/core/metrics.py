"""What one episode scores, and how a metrics row stores it: the return, speeds, tracking error,
yaw rate and smoothness of an episode from its true observations, and `METRICS`, the row's schema
(name -> decimals). The episode is any record with the fields of `learn.loop.Episode` (true_obs
(T + 1, 18), actions (T, 12), command (T, 8), length (), fell ())."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_mbrl.core import tasks
from mjx_mbrl.core.config import Config
from mjx_mbrl.core.obs import history_at

# Metrics of one episode (episode_metrics) as a row stores them: name -> decimals.
METRICS = {"return": 5, "mean_speed": 5, "mean_speed_const": 5, "tracking_error": 5, "mean_yaw_rate_const": 4,
           "smoothness": 6}


def episode_metrics(cfg: Config, ep) -> dict:
    """Return, speeds and tracking error of one episode from its observations (true states)."""
    T = ep.actions.shape[0]
    dt = cfg.robot.control_dt
    t = jnp.arange(1, T + 1)
    valid = t <= ep.length
    hist = jax.vmap(lambda k: history_at(ep.true_obs, k, cfg.state_frames))(t)
    rewards = jax.vmap(lambda h, a, k: tasks.reward(h, a, k * dt, cfg.task, dt)[0])(hist, ep.actions, t)
    v = ep.true_obs[1:, 0]
    v_des = tasks.desired_speed(t * dt, cfg.task)
    const = valid & (t * dt >= cfg.task.ramp_time)
    mean = lambda x, m: jnp.sum(jnp.where(m, x, 0.0)) / jnp.maximum(jnp.sum(m), 1)
    yaw_rate = jax.vmap(lambda h: tasks.yaw_rate_deg(h, dt))(hist)
    # smoothness (Fig. 6d): mean squared change of the commanded motor angles per control step, rad^2
    dcmd = jnp.mean(jnp.diff(ep.command, axis=0) ** 2, axis=1)
    # return: the reward integrated over the episode (sum of r dt, 7.5 s at the paper's sizes), the
    # scale on which the paper's Table 1 values (about -0.4 for a good gait) read as a tracking error
    return {"return": jnp.sum(jnp.where(valid, rewards, 0.0)) * dt, "mean_speed": mean(v, valid),
            "mean_speed_const": mean(v, const), "tracking_error": mean(jnp.abs(v - v_des), valid),
            "mean_yaw_rate_const": mean(yaw_rate, const), "smoothness": mean(dcmd, valid[1:]),
            "fell": ep.fell, "length": ep.length}


def episode_metrics_fn(cfg: Config):
    """Jitted metrics of a (runs, episodes) batch of episodes."""
    return jax.jit(jax.vmap(jax.vmap(lambda ep: episode_metrics(cfg, ep))))
