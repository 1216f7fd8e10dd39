"""Cross-entropy method with time-correlated sampling noise (paper Sec. 3.2, Eq. 3-4).

The planner knows nothing of the robot: it takes a step function, a reward function and an
initial state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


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
