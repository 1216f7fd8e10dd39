"""What the metrics rows say, on trajectories whose values are known (float64 references written
from the definitions in docs, not from loop.py), and the statistics of the exploration actions."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.core.config import Config, ExploreConfig, TaskConfig
from mjx_mbrl.learn import loop
from mjx_mbrl.sim import tg
from mjx_mbrl.core.metrics import episode_metrics

DT = 0.006


def _episode(T, length, w_rad_s, yaw0):
    """A made-up episode: forward speed 0.2 + 0.004 k at step k, lateral 0.05, roll 0.02, pitch
    -0.03, yaw yaw0 + w k dt (wrapping through +-pi), motor commands 1 + 1e-4 k^2 at step k (their change grows along the episode)."""
    k = np.arange(T + 1, dtype=np.float64)
    obs = np.zeros((T + 1, 18))
    obs[:, 0], obs[:, 1] = 0.2 + 0.004 * k, 0.05
    obs[:, 3], obs[:, 4] = 0.02, -0.03
    obs[:, 5] = np.mod(yaw0 + w_rad_s * k * DT + math.pi, 2 * math.pi) - math.pi
    command = 1.0 + 1e-4 * np.arange(T)[:, None] ** 2 * np.ones(8)
    ep = loop.Episode(obs=jnp.asarray(obs, jnp.float32), true_obs=jnp.asarray(obs, jnp.float32),
                      actions=jnp.zeros((T, 12)), length=jnp.int32(length), fell=jnp.asarray(length < T),
                      qpos=jnp.zeros((T + 1, 19)), command=jnp.asarray(command, jnp.float32))
    return ep, obs


@pytest.mark.parametrize("length", [300, 210])  # whole, and a fall after 210 of 300 steps
def test_episode_metrics_on_a_known_trajectory(length):
    T, w = 300, 0.4  # 1.8 s; yaw rate 0.4 rad/s = 22.918 deg/s, wrapping at step ~40
    task = TaskConfig(top_speed=0.5, ramp_time=0.6, episode_time=T * DT)
    cfg = Config.smoke().replace(task=task).validate()
    ep, obs = _episode(T, length, w, yaw0=3.0)
    got = {k: float(v) for k, v in jax.jit(lambda e: episode_metrics(cfg, e))(ep).items()}

    t = np.arange(1, length + 1) * DT  # the valid steps' times
    v = obs[1:length + 1, 0]
    v_des = 0.5 * np.minimum(t / 0.6, 1.0)
    const = t >= 0.6
    # smoothness: mean squared change between the commands of consecutive valid steps (Fig. 6d)
    # the forward task's reward (paper Eq. 5): -|v - v_des| - 0.001 |yaw (rad)| - 0.01 (roll^2 + pitch^2)
    r = -np.abs(v - v_des) - 0.001 * np.abs(obs[1:length + 1, 5]) - 0.01 * (0.02**2 + 0.03**2)
    want = {"return": r.sum() * DT, "mean_speed": v.mean(), "mean_speed_const": v[const].mean(),
            "tracking_error": np.abs(v - v_des).mean(), "mean_yaw_rate_const": math.degrees(w),
            "smoothness": np.mean((1e-4 * (2 * np.arange(length - 1) + 1)) ** 2), "length": length, "fell": float(length < T)}
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=2e-4, abs=1e-6), (key, got[key], value)


def test_exploration_actions_have_the_configured_mean_spread_and_correlation():
    """Each of the 12 dimensions is the TG's nominal action plus N(0, std^2) noise with
    lag-k autocorrelation gamma^k, clipped to the bounds: its mean and spread are those of a
    clipped normal (computed here by quadrature) and, where clipping is rare, corr(k) = gamma^k."""
    ex = ExploreConfig(episodes=1, swing_std=0.1, extension_std=0.06, rate_std=3.0, gamma=0.9)
    cfg = Config.smoke().replace(explore=ex).validate()
    R, T = 400, 500
    acts = np.asarray(jax.jit(jax.vmap(lambda k: loop.exploration_actions(k, cfg, T, True)))(
        jax.random.split(jax.random.PRNGKey(3), R)), np.float64)  # (R, T, 12)
    low, high = (np.asarray(b, np.float64) for b in tg.bounds(cfg.robot, cfg.tg, True))
    mu = np.asarray(tg.nominal_action(cfg.tg), np.float64)
    std = np.array([ex.swing_std] * 4 + [ex.extension_std] * 4 + [ex.rate_std] * 4)
    z = np.linspace(-8, 8, 20001)
    pdf = np.exp(-0.5 * z**2) / math.sqrt(2 * math.pi)
    for d in range(12):
        x = np.clip(mu[d] + std[d] * z, low[d], high[d])
        m1 = np.trapezoid(x * pdf, z)
        sd = math.sqrt(np.trapezoid((x - m1) ** 2 * pdf, z))
        a = acts[..., d]
        # R sequences of T steps with correlation time (1 + g) / (1 - g) = 19 steps: ~R T / 19
        # independent draws; 5 sigma
        n_eff = R * T / 19
        assert abs(a.mean() - m1) < 5 * sd / math.sqrt(n_eff) + 1e-6, (d, a.mean(), m1)
        assert abs(a.std() - sd) < 5 * sd * math.sqrt(2 / n_eff) + 1e-6, (d, a.std(), sd)
        clipped = np.mean((a <= low[d] + 1e-7) | (a >= high[d] - 1e-7))
        if clipped < 0.01:
            c = a - a.mean()
            for lag in (1, 5, 20):
                corr = np.mean(c[:, lag:] * c[:, :-lag]) / c.var()
                assert abs(corr - 0.9**lag) < 0.03, (d, lag, corr)
