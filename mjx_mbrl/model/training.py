"""Training the dynamics model: the normaliser fitted to the buffer, the train state, and one
training phase of Adam updates on the multi-step loss over the buffer's windows (ensembles alike)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from mjx_mbrl.core.config import ModelConfig
from mjx_mbrl.model import buffer as buf_lib
from mjx_mbrl.model.losses import multi_step_loss
from mjx_mbrl.model.network import Dynamics, ModelParams, Normalizer


# -- normaliser ---------------------------------------------------------------------------------


def fit_normalizer(model: Dynamics, buf: buf_lib.Buffer, mask, floor: float = 1e-3) -> Normalizer:
    """Mean and std of network inputs and targets over the buffer's valid transitions in `mask`."""
    hist, act, nxt, valid = buf_lib.transitions(buf, model.spec.history, mask)
    x = jax.vmap(model.spec.features)(hist, act)
    y = jax.vmap(model.spec.delta)(hist[:, -1], nxt)
    w = valid.astype(jnp.float32)[:, None]
    n = jnp.maximum(jnp.sum(w), 1.0)

    def stats(v):
        mean = jnp.sum(v * w, 0) / n
        std = jnp.sqrt(jnp.sum(w * (v - mean) ** 2, 0) / n)
        # a constant input (std ~ 0) is left unscaled rather than blown up
        return mean, jnp.where(std < floor, 1.0, std)

    (xm, xs), (ym, ys) = stats(x), stats(y)
    return Normalizer(xm, xs, ym, ys)


# -- training -----------------------------------------------------------------------------------


@struct.dataclass
class TrainState:
    params: ModelParams  # the latest weights (training continues from these)
    best: ModelParams  # the weights with the lowest validation loss: what the planner uses
    opt_state: Any
    updates: jax.Array  # () int32 minibatch updates so far


def make_optimizer(mcfg: ModelConfig):
    return optax.chain(optax.clip_by_global_norm(mcfg.grad_clip), optax.adam(mcfg.learning_rate))


def init_train_state(model: Dynamics, mcfg: ModelConfig, key) -> TrainState:
    mp = model.init(key)
    opt_init = make_optimizer(mcfg).init
    opt_state = opt_init(mp.net) if model.ensemble == 1 else jax.vmap(opt_init)(mp.net)
    return TrainState(mp, mp, opt_state, jnp.zeros((), jnp.int32))


def _last_layer_only(updates):
    """The updates with every layer's but the network's last (its highest-numbered Dense) zeroed."""
    layers = updates["params"]
    last = max(layers, key=lambda name: int(name.rsplit("_", 1)[1]))
    return {"params": {name: u if name == last else jax.tree.map(jnp.zeros_like, u) for name, u in layers.items()}}


@struct.dataclass
class Phase:
    """A training phase's traced inputs beside the buffer: the loss's n (`multi_step`, a knob,
    <= mcfg.multi_step) and how many of the newest episodes the run collected itself
    (`own_episodes`; None: all)."""

    multi_step: Any
    own_episodes: Any = None


def _phase_data(model: Dynamics, mcfg: ModelConfig, state: TrainState, buf: buf_lib.Buffer, m, own_episodes):
    """A phase's data: the windows' weights (None: uniform), the training and validation episode
    masks (validation falls back to training while no `m`-step window is held out), whether one
    is, and the normaliser (refit on the training episodes unless only the last layer trains)."""
    weights = None if own_episodes is None or mcfg.prior_weight == 1.0 else \
        buf_lib.own_weights(buf, own_episodes, mcfg.prior_weight)
    train_mask = buf_lib.split_mask(buf, mcfg.val_every, validation=False)
    val_mask = buf_lib.split_mask(buf, mcfg.val_every, validation=True)
    has_val = jnp.sum(buf_lib.window_counts(buf, m, val_mask)) > 0
    val_mask = jnp.where(has_val, val_mask, train_mask)
    norm = state.params.norm if mcfg.finetune == "last" else fit_normalizer(model, buf, train_mask)
    return weights, train_mask, val_mask, has_val, norm


def train(model: Dynamics, mcfg: ModelConfig, state: TrainState, buf: buf_lib.Buffer, key, phase: Phase):
    """One training phase on everything in the buffer: refit the normaliser, then `epochs` epochs
    of `steps_per_epoch` Adam updates on uniformly drawn n-step windows; keep the epoch with the
    lowest loss on the held-out episodes (the training loss if none is held out yet).
    `phase.multi_step` (a knob, traced, <= mcfg.multi_step) is the loss's n, computed
    inside windows padded to mcfg.multi_step so that one compile serves several n.
    `phase.own_episodes` (traced; default all): how many of the newest episodes the run collected itself;
    the older ones' windows are drawn with weight mcfg.prior_weight. mcfg.finetune "last" keeps the
    normaliser and every layer but the last. mcfg.train_dtype sets the number type of the training
    loss's products (the validation loss stays float32); mcfg.loss_unroll the loss recursion's unroll;
    mcfg.loss_rollout how it rolls out (multi_step_loss's `rollout`).
    An ensemble's members train alike, member k from its own weights with key split(key, members)[k]
    (its own minibatches and validation draw), each keeping its own best epoch; the metrics are
    their means.
    Pure in (state, buf, key), so it vmaps over seeds. Returns (state, metrics)."""
    if model.ensemble > 1:
        return _train_ensemble(model, mcfg, state, buf, key, phase)
    opt = make_optimizer(mcfg)
    n = mcfg.multi_step  # the windows' (padded) length
    m = phase.multi_step  # the loss's n
    weights, train_mask, val_mask, has_val, norm = _phase_data(model, mcfg, state, buf, m, phase.own_episodes)
    last_only = mcfg.finetune == "last"
    params = state.params.replace(norm=norm)
    k_val, k_train = jax.random.split(key)
    val_batch = buf_lib.sample_windows(buf, k_val, mcfg.val_windows, n, model.spec.history, val_mask, m, weights)

    def val_loss(mp):
        return multi_step_loss(model, mp, *val_batch, steps=m, unroll=mcfg.loss_unroll, rollout=mcfg.loss_rollout)

    fit_model = dataclasses.replace(model, dtype=mcfg.train_dtype)

    def update(carry, k):
        net, opt_state = carry
        batch = buf_lib.sample_windows(buf, k, mcfg.batch_size, n, model.spec.history, train_mask, m, weights)
        loss, grads = jax.value_and_grad(lambda w: multi_step_loss(
            fit_model, ModelParams(w, norm), *batch, steps=m, unroll=mcfg.loss_unroll, rollout=mcfg.loss_rollout))(net)
        upd, opt_state = opt.update(grads, opt_state, net)
        if last_only:
            upd = _last_layer_only(upd)
        return (optax.apply_updates(net, upd), opt_state), loss

    def epoch(carry, k):
        net, opt_state, best_net, best_val = carry
        (net, opt_state), losses = jax.lax.scan(
            update, (net, opt_state), jax.random.split(k, mcfg.steps_per_epoch))
        v = val_loss(ModelParams(net, norm))
        better = v < best_val
        best_net = jax.tree.map(lambda a, b: jnp.where(better, a, b), net, best_net)
        return (net, opt_state, best_net, jnp.minimum(v, best_val)), (jnp.mean(losses), v)

    init_val = val_loss(params)
    (net, opt_state, best_net, best_val), (train_losses, val_losses) = jax.lax.scan(
        epoch, (params.net, state.opt_state, params.net, init_val), jax.random.split(k_train, mcfg.epochs))
    new = TrainState(ModelParams(net, norm), ModelParams(best_net, norm), opt_state,
                     state.updates + mcfg.epochs * mcfg.steps_per_epoch)
    metrics = {"train_loss": train_losses, "val_loss": val_losses, "best_val_loss": best_val,
               "initial_val_loss": init_val, "held_out": has_val}
    return new, metrics


def _train_ensemble(model, mcfg, state, buf, key, phase: Phase):
    one = model.member

    def member(net, best, opt_state, k):
        st = TrainState(state.params.replace(net=net), state.best.replace(net=best), opt_state, state.updates)
        return train(one, mcfg, st, buf, k, phase)

    new, metrics = jax.vmap(member)(state.params.net, state.best.net, state.opt_state,
                                    jax.random.split(key, model.ensemble))
    first = lambda tree: jax.tree.map(lambda x: x[0], tree)  # the same in every member
    norm, updates = first(new.params.norm), new.updates[0]
    metrics = {k: (v[0] if k == "held_out" else jnp.mean(v, 0)) for k, v in metrics.items()}
    return TrainState(ModelParams(new.params.net, norm), ModelParams(new.best.net, norm), new.opt_state, updates), metrics
