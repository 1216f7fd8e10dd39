"""Cross-entropy method with time-correlated sampling noise (paper Sec. 3.2, Eq. 3-4).

The planner knows nothing of the robot: it takes a step function, a reward function and an
initial state.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.config import CEMConfig
from mjx_mbrl.rollout import rollout


def correlated_noise(key, shape, gamma):
    """Samples (..., H, A) with n_1 = u_1, n_t = gamma n_{t-1} + sqrt(1 - gamma^2) u_t, u ~ N(0, 1):
    each marginal is N(0, 1) and the lag-1 autocorrelation is gamma (Eq. 3)."""
    u = jax.random.normal(key, shape)
    u = jnp.moveaxis(u, -2, 0)  # time first for the scan
    scale = jnp.sqrt(1.0 - gamma**2)

    def body(prev, u_t):
        n_t = gamma * prev + scale * u_t
        return n_t, n_t

    _, rest = jax.lax.scan(body, u[0], u[1:])
    return jnp.moveaxis(jnp.concatenate([u[:1], rest], 0), 0, -2)


@struct.dataclass
class CEMResult:
    mean: jax.Array  # (H, A) the plan: the elite mean of the last iteration
    std: jax.Array  # (H, A)
    best: jax.Array  # (H, A) the best sample seen
    best_return: jax.Array  # ()
    elite_returns: jax.Array  # (iterations,) mean elite return per iteration


def sequence_return(step: Callable, reward: Callable, state, actions, unroll: int = 1):
    """Sum of reward(next state, action) along a rollout of `actions` (H, A) from `state`."""
    _, r = rollout(step, state, actions, reward, unroll)
    return jnp.sum(r)


def plan(cfg: CEMConfig, step: Callable, reward: Callable, state, mean, key, low, high) -> CEMResult:
    """Maximise the return of an H-step action sequence from `state` by CEM.

    step(state, action) -> state and reward(state, action) -> () define the problem; `mean` (H, A)
    is the warm start; samples a_t = mu_t + sigma_t n_t with time-correlated n (Eq. 3-4), clipped
    to [low, high]."""
    half = 0.5 * (high - low)
    std0 = jnp.broadcast_to(cfg.init_std * half, mean.shape)
    floor = cfg.min_std * half
    evaluate = jax.vmap(lambda a: sequence_return(step, reward, state, a, cfg.unroll))

    def iteration(carry, k):
        mu, sigma, best, best_r = carry
        noise = correlated_noise(k, (cfg.population,) + mu.shape, cfg.gamma)
        samples = jnp.clip(mu + sigma * noise, low, high)
        returns = evaluate(samples)
        top, idx = jax.lax.top_k(returns, cfg.elites)
        elite = samples[idx]
        better = top[0] > best_r
        best = jnp.where(better, elite[0], best)
        best_r = jnp.where(better, top[0], best_r)
        return (elite.mean(0), jnp.maximum(elite.std(0), floor), best, best_r), jnp.mean(top)

    (mu, sigma, best, best_r), elite_returns = jax.lax.scan(
        iteration, (mean, std0, mean, -jnp.inf), jax.random.split(key, cfg.iterations))
    return CEMResult(mu, sigma, best, best_r, elite_returns)


def shift(mean, k: int):
    """Warm start: drop the first k steps of a plan and repeat its last action."""
    return jnp.concatenate([mean[k:], jnp.repeat(mean[-1:], k, axis=0)], 0)
