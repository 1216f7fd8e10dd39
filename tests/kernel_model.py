"""The model the kernel tests run (test_fused.py, test_fused_plan.py): random weights, a normaliser
far from the identity, and a start history whose yaw crosses +-pi, so that the folded normaliser
and the relative yaw's wrap are exercised."""

import jax
import jax.numpy as jnp

from mjx_mbrl.core import obs as O
from mjx_mbrl.model import network


def model_and_history(cfg):
    """(model, params, history (4, 18), a spare key) for `cfg`'s model."""
    model = network.build(cfg)
    k = jax.random.split(jax.random.PRNGKey(0), 8)
    mp = model.init(k[0])
    dx, dy = model.in_dim, model.spec.delta_dim
    mp = mp.replace(norm=network.Normalizer(
        0.3 * jax.random.normal(k[1], (dx,)), jnp.exp(0.3 * jax.random.normal(k[2], (dx,))),
        0.01 * jax.random.normal(k[3], (dy,)), 0.05 * jnp.exp(0.3 * jax.random.normal(k[4], (dy,)))))
    hist = jnp.concatenate([0.5 * jax.random.normal(k[5], (4, 14)), 2 * jnp.pi * jax.random.uniform(k[6], (4, 4))], 1)
    hist = hist.at[:, O.YAW].set(jnp.array([3.13, 3.139, -3.14, -3.135]))
    return model, mp, hist, k[7]
