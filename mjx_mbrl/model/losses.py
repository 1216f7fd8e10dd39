"""The dynamics model's losses (paper Eq. 1-2): single- and multi-step, the multi-step one also
through the planner's carried rollout (carried.py) or its Pallas kernels (fused_loss.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_mbrl.model import carried as carried_rollout
from mjx_mbrl.model import fused_loss
from mjx_mbrl.model.network import _ACT, Dynamics, ModelParams, carried_unsupported


# -- losses (Eq. 1 and Eq. 2) --------------------------------------------------------------------
# Squared errors are measured on normalised differences (each component divided by its data std),
# i.e. Eq. 1-2 with a diagonal metric, so that angles, speeds and motor angles weigh alike.


def single_step_loss(model: Dynamics, mp: ModelParams, history, action, next_obs, valid=None):
    """Eq. 1. history (B, H, D), action (B, A), next_obs (B, D)."""
    def one(h, a, nxt):
        err = model.target_normalized(mp, h[-1], nxt) - model.delta_normalized(mp, h, a)
        return jnp.sum(err**2)
    return _masked_mean(jax.vmap(one)(history, action, next_obs), valid)


def multi_step_loss(model: Dynamics, mp: ModelParams, hist0, actions, obs, valid=None, steps=None, unroll=1,
                    rollout: str = "step"):
    """Eq. 2. hist0 (B, H, D) true history at t, actions (B, n, A), obs (B, n + 1, D) true
    observations t .. t + n. Each term compares the true difference s_{t+tau} - s_{t+tau-1} with
    the model's prediction from its own recursively predicted history; gradients flow through the
    whole recursion. `steps` (traced, <= n; default n) averages over the first `steps` terms only:
    the rest is padding. `unroll`: recursion steps per loop iteration (the same sums). `rollout`
    (model.loss_rollout): "step" runs `Dynamics.step` each step (the reference); "carried" the
    planner's carried rollout (carried.carried; Minitaur models of one hidden layer); "fused" the
    same recursion as Pallas kernels, forward and backward (fused_loss.fused_carried; interpreted,
    slowly, off a GPU): the same sums within rounding."""
    if rollout == "step":
        def one(h0, acts, ob):
            def body(h, k):
                pred = model.delta_normalized(mp, h, acts[k])
                err = model.target_normalized(mp, ob[k], ob[k + 1]) - pred
                return model.advance(h, acts[k], mp.norm.y_mean + mp.norm.y_std * pred), jnp.sum(err**2)
            return jax.lax.scan(body, h0, jnp.arange(acts.shape[0]), unroll=unroll)[1]
        errs = jax.vmap(one)(hist0, actions, obs)  # (B, n)
    elif rollout in ("carried", "fused"):
        errs = _carried_errors(model, mp, (hist0, actions, obs), rollout, unroll)
    else:
        raise ValueError(f"multi_step_loss: unknown rollout {rollout!r}")
    if steps is None:
        per_window = jnp.mean(errs, 1)
    else:
        per_window = jnp.sum(jnp.where(jnp.arange(errs.shape[1]) < steps, errs, 0.0), 1) / steps
    return _masked_mean(per_window, valid)


def _carried_errors(model: Dynamics, mp: ModelParams, data, rollout: str, unroll: int):
    """The multi-step loss's squared errors (B, n) on data (hist0, actions, obs) from carried.carried
    (`rollout` "carried") or its kernels ("fused"): its predicted differences (normaliser folded
    into the weights) against the true ones, measured in the normaliser's units."""
    hist0, actions, obs = data
    why = carried_unsupported(model)
    if why:
        raise ValueError(f"the {rollout} loss cannot run this model: {why}")
    # float32 models multiply in their weights' own type (float64 under jax_enable_x64)
    dtype = jnp.dtype(model.dtype) if model.dtype != "float32" else mp.net["params"]["Dense_0"]["kernel"].dtype
    fd = carried_rollout.fold(mp, dtype)
    rec = carried_rollout.Recursion(model.spec, _ACT[model.activation], dtype, unroll)
    if rollout == "fused":
        pred = fused_loss.fused_carried(fd, rec, hist0, actions)
    else:
        pred = carried_rollout.carried(fd, rec, hist0, actions)[1]
    true = jax.vmap(jax.vmap(model.spec.delta))(obs[:, :-1], obs[:, 1:])  # (B, n, 14)
    return jnp.sum(((true - jnp.swapaxes(pred, 0, 1)) / mp.norm.y_std) ** 2, -1)


def _masked_mean(x, valid):
    if valid is None:
        return jnp.mean(x)
    w = valid.astype(x.dtype)
    return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)
