"""Learned dynamics: an MLP predicting the state difference, its normaliser, the single- and
multi-step losses (paper Eq. 1-2), training and open-loop evaluation.

A `Spec` fixes what the model sees and predicts for one kind of observation:
  features(history (H, D), action (A,)) -> network input
  delta(obs, next_obs)                 -> the state difference the network predicts
  next_obs(obs, action, delta)         -> the next observation from a predicted difference
`MinitaurSpec` is the robot's; `PlainSpec` is a plain vector state (toy systems, tests).

Minitaur choices. The TG phases are known exactly from the action (phi <- phi + omega dt mod
2 pi, with omega the clipped action, as the robot does), so the model propagates them analytically
and predicts only the 14 physical components; predicting a wrapping angle would waste capacity and
add error the planner would then chase. Inputs drop the absolute yaw (the dynamics do not depend
on heading; the velocity is already in the heading frame) and keep yaw relative to the newest
frame, and phases enter as sin/cos so that the wrap at 2 pi is smooth.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from mjx_mbrl.model import buffer as buf_lib
from mjx_mbrl.model import carried as carried_rollout
from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import ModelConfig
from mjx_mbrl.core.rollout import rollout


@dataclass(frozen=True)
class MinitaurSpec:
    """Observation (18,) = [vel 3, roll, pitch, yaw, motors 8, phases 4]; action (12,)."""

    control_dt: float
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    history: int = 4
    obs_dim: int = O.DIM
    act_dim: int = 12
    delta_dim: int = 14

    @classmethod
    def from_config(cls, cfg) -> "MinitaurSpec":
        from mjx_mbrl.sim import tg

        low, high = tg.any_bounds(cfg.robot, cfg.tg)
        return cls(cfg.robot.control_dt, tuple(float(v) for v in low), tuple(float(v) for v in high),
                   cfg.robot.history)

    def _clip(self, action):
        return jnp.clip(action, jnp.asarray(self.action_low), jnp.asarray(self.action_high))

    def features(self, history, action):
        yaw_rel = O.wrap(history[:, O.YAW] - history[-1, O.YAW])
        ph = history[:, O.PHASES]
        frames = jnp.concatenate(
            [history[:, : O.YAW], yaw_rel[:, None], history[:, O.MOTORS], jnp.sin(ph), jnp.cos(ph)], axis=1)
        return jnp.concatenate([frames.reshape(-1), self._clip(action)])

    def delta(self, obs, next_obs):
        d = next_obs[O.PHYSICAL] - obs[O.PHYSICAL]
        return d.at[O.YAW].set(O.wrap(d[O.YAW]))

    def next_obs(self, obs, action, delta):
        phys = obs[O.PHYSICAL] + delta
        phys = phys.at[O.YAW].set(O.wrap(phys[O.YAW]))
        phase = jnp.mod(obs[O.PHASES] + self._clip(action)[8:12] * self.control_dt, O.TWO_PI)
        return jnp.concatenate([phys, phase])


@dataclass(frozen=True)
class PlainSpec:
    """A plain vector state: features = [history flattened, action], delta = next - obs."""

    obs_dim: int
    act_dim: int
    history: int = 1

    @property
    def delta_dim(self) -> int:
        return self.obs_dim

    def features(self, history, action):
        return jnp.concatenate([history.reshape(-1), action])

    def delta(self, obs, next_obs):
        return next_obs - obs

    def next_obs(self, obs, action, delta):
        return obs + delta


_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu, "swish": jax.nn.swish}


class MLP(nn.Module):
    hidden: tuple[int, ...]
    out: int
    activation: str = "tanh"
    dtype: str = "float32"  # "bfloat16": bfloat16 products, float32 accumulation and activations

    @nn.compact
    def __call__(self, x):
        kw = {} if self.dtype == "float32" else {
            "dtype": jnp.dtype(self.dtype),
            "dot_general": functools.partial(jax.lax.dot_general, preferred_element_type=jnp.float32)}
        for h in self.hidden:
            x = _ACT[self.activation](nn.Dense(h, **kw)(x))
        return nn.Dense(self.out, **kw)(x)


@struct.dataclass
class Normalizer:
    x_mean: jax.Array
    x_std: jax.Array
    y_mean: jax.Array
    y_std: jax.Array


@struct.dataclass
class ModelParams:
    """Everything a planner needs to run the model: network weights and the normaliser."""

    net: Any
    norm: Normalizer


@dataclass(frozen=True)
class Dynamics:
    spec: Any
    hidden: tuple[int, ...] = (256,)
    activation: str = "tanh"
    ensemble: int = 1  # > 1: the network's weights carry a leading member axis; predictions are the mean
    dtype: str = "float32"  # the network's products (MLP.dtype); training sets it from model.train_dtype

    @classmethod
    def from_config(cls, spec, mcfg: ModelConfig) -> "Dynamics":
        return cls(spec, tuple(mcfg.hidden), mcfg.activation, mcfg.ensemble)

    @property
    def member(self) -> "Dynamics":
        """One member of the ensemble (the model itself when it is one network)."""
        return dataclasses.replace(self, ensemble=1)

    @property
    def net(self) -> MLP:
        return MLP(self.hidden, self.spec.delta_dim, self.activation, self.dtype)

    @property
    def in_dim(self) -> int:
        return int(self.spec.features(jnp.zeros((self.spec.history, self.spec.obs_dim)),
                                      jnp.zeros(self.spec.act_dim)).shape[0])

    def init(self, key) -> ModelParams:
        if self.ensemble == 1:
            net = self.net.init(key, jnp.zeros(self.in_dim))
        else:
            net = jax.vmap(lambda k: self.net.init(k, jnp.zeros(self.in_dim)))(jax.random.split(key, self.ensemble))
        dx, dy = self.in_dim, self.spec.delta_dim
        norm = Normalizer(jnp.zeros(dx), jnp.ones(dx), jnp.zeros(dy), jnp.ones(dy))
        return ModelParams(net, norm)

    def apply_net(self, net, x):
        """The network on normalised inputs x: the members' mean for an ensemble."""
        if self.ensemble == 1:
            return self.net.apply(net, x)
        return jnp.mean(jax.vmap(lambda w: self.net.apply(w, x))(net), 0)

    def merged(self, mp: ModelParams) -> tuple["Dynamics", ModelParams]:
        """The same predictions from one network where that is exact: the mean of K members with one
        hidden layer of h units is one network of K*h units (their first layers side by side, their
        output layers stacked and divided by K, their output biases averaged), whose products are
        one matrix product a layer instead of K batched ones. Any other model comes back as it is."""
        if self.ensemble == 1 or len(self.hidden) != 1:
            return self, mp
        K, (h,) = self.ensemble, self.hidden
        p = mp.net["params"]
        w1, b1 = p["Dense_0"]["kernel"], p["Dense_0"]["bias"]  # (K, in, h), (K, h)
        w2, b2 = p["Dense_1"]["kernel"], p["Dense_1"]["bias"]  # (K, h, out), (K, out)
        net = {"params": {"Dense_0": {"kernel": jnp.moveaxis(w1, 0, 1).reshape(w1.shape[1], K * h),
                                      "bias": b1.reshape(K * h)},
                          "Dense_1": {"kernel": w2.reshape(K * h, w2.shape[2]) / K, "bias": jnp.mean(b2, 0)}}}
        return dataclasses.replace(self, hidden=(K * h,), ensemble=1), mp.replace(net=net)

    def delta_normalized(self, mp: ModelParams, history, action):
        x = (self.spec.features(history, action) - mp.norm.x_mean) / mp.norm.x_std
        return self.apply_net(mp.net, x)

    def delta(self, mp: ModelParams, history, action):
        return mp.norm.y_mean + mp.norm.y_std * self.delta_normalized(mp, history, action)

    def advance(self, history, action, delta):
        """Shift the history (H, D) by the next observation that `delta` implies."""
        nxt = self.spec.next_obs(history[-1], action, delta)
        return jnp.concatenate([history[1:], nxt[None]], 0)

    def step(self, mp: ModelParams, history, action):
        """history (H, D), action (A,) -> the history shifted by the predicted next observation."""
        return self.advance(history, action, self.delta(mp, history, action))

    def target_normalized(self, mp: ModelParams, obs, next_obs):
        return (self.spec.delta(obs, next_obs) - mp.norm.y_mean) / mp.norm.y_std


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
                    carried=False):
    """Eq. 2. hist0 (B, H, D) true history at t, actions (B, n, A), obs (B, n + 1, D) true
    observations t .. t + n. Each term compares the true difference s_{t+tau} - s_{t+tau-1} with
    the model's prediction from its own recursively predicted history; gradients flow through the
    whole recursion. `steps` (traced, <= n; default n) averages over the first `steps` terms only:
    the rest is padding. `unroll`: recursion steps per loop iteration (the same sums). `carried`:
    the recursion as the planner's carried rollout (carried.carried; Minitaur models of one hidden
    layer), the same sums within rounding."""
    if carried:
        errs = _carried_errors(model, mp, hist0, actions, obs, unroll)
    else:
        def one(h0, acts, ob):
            def body(h, k):
                pred = model.delta_normalized(mp, h, acts[k])
                err = model.target_normalized(mp, ob[k], ob[k + 1]) - pred
                return model.advance(h, acts[k], mp.norm.y_mean + mp.norm.y_std * pred), jnp.sum(err**2)
            return jax.lax.scan(body, h0, jnp.arange(acts.shape[0]), unroll=unroll)[1]
        errs = jax.vmap(one)(hist0, actions, obs)  # (B, n)
    if steps is None:
        per_window = jnp.mean(errs, 1)
    else:
        per_window = jnp.sum(jnp.where(jnp.arange(errs.shape[1]) < steps, errs, 0.0), 1) / steps
    return _masked_mean(per_window, valid)


def carried_unsupported(model) -> str | None:
    """Why the carried rollout (model/carried.py) and the fused kernels built on its layout cannot
    run this model (None if they can)."""
    if not isinstance(model.spec, MinitaurSpec):
        return "it needs the Minitaur's observation layout"
    if len(model.hidden) != 1:
        return f"it runs models of one hidden layer, not {len(model.hidden)}"
    return None


def _carried_errors(model: Dynamics, mp: ModelParams, hist0, actions, obs, unroll):
    """The multi-step loss's squared errors (B, n) from carried.carried: its predicted differences
    (normaliser folded into the weights) against the true ones, measured in the normaliser's units."""
    why = carried_unsupported(model)
    if why:
        raise ValueError(f"the carried loss cannot run this model: {why}")
    # float32 models multiply in their weights' own type (float64 under jax_enable_x64)
    dtype = jnp.dtype(model.dtype) if model.dtype != "float32" else mp.net["params"]["Dense_0"]["kernel"].dtype
    fd = carried_rollout.fold(mp, dtype)
    pred = carried_rollout.carried(fd, model.spec, hist0, actions, _ACT[model.activation], dtype, unroll)[1]
    true = jax.vmap(jax.vmap(model.spec.delta))(obs[:, :-1], obs[:, 1:])  # (B, n, 14)
    return jnp.sum(((true - jnp.swapaxes(pred, 0, 1)) / mp.norm.y_std) ** 2, -1)


def _masked_mean(x, valid):
    if valid is None:
        return jnp.mean(x)
    w = valid.astype(x.dtype)
    return jnp.sum(x * w) / jnp.maximum(jnp.sum(w), 1.0)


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


def train(model: Dynamics, mcfg: ModelConfig, state: TrainState, buf: buf_lib.Buffer, key, multi_step,
          own_episodes=None):
    """One training phase on everything in the buffer: refit the normaliser, then `epochs` epochs
    of `steps_per_epoch` Adam updates on uniformly drawn n-step windows; keep the epoch with the
    lowest loss on the held-out episodes (the training loss if none is held out yet).
    `multi_step` (a knob, traced, <= mcfg.multi_step) is the loss's n, computed
    inside windows padded to mcfg.multi_step so that one compile serves several n.
    `own_episodes` (traced; default all): how many of the newest episodes the run collected itself;
    the older ones' windows are drawn with weight mcfg.prior_weight. mcfg.finetune "last" keeps the
    normaliser and every layer but the last. mcfg.train_dtype sets the number type of the training
    loss's products (the validation loss stays float32); mcfg.loss_unroll the loss recursion's unroll;
    mcfg.loss_rollout how it rolls out (multi_step_loss's `carried`).
    An ensemble's members train alike, member k from its own weights with key split(key, members)[k]
    (its own minibatches and validation draw), each keeping its own best epoch; the metrics are
    their means.
    Pure in (state, buf, key), so it vmaps over seeds. Returns (state, metrics)."""
    if model.ensemble > 1:
        return _train_ensemble(model, mcfg, state, buf, key, multi_step, own_episodes)
    opt = make_optimizer(mcfg)
    hist_len = model.spec.history
    n = mcfg.multi_step  # the windows' (padded) length
    m = multi_step  # the loss's n
    weights = None if own_episodes is None or mcfg.prior_weight == 1.0 else \
        buf_lib.own_weights(buf, own_episodes, mcfg.prior_weight)
    last_only = mcfg.finetune == "last"
    train_mask = buf_lib.split_mask(buf, mcfg.val_every, validation=False)
    val_mask = buf_lib.split_mask(buf, mcfg.val_every, validation=True)
    has_val = jnp.sum(buf_lib.window_counts(buf, m, val_mask)) > 0
    val_mask = jnp.where(has_val, val_mask, train_mask)
    norm = state.params.norm if last_only else fit_normalizer(model, buf, train_mask)
    params = state.params.replace(norm=norm)
    k_val, k_train = jax.random.split(key)
    val_batch = buf_lib.sample_windows(buf, k_val, mcfg.val_windows, n, hist_len, val_mask, m, weights)

    carried = mcfg.loss_rollout == "carried"

    def val_loss(mp):
        return multi_step_loss(model, mp, *val_batch, steps=m, unroll=mcfg.loss_unroll, carried=carried)

    fit_model = dataclasses.replace(model, dtype=mcfg.train_dtype)

    def update(carry, k):
        net, opt_state = carry
        batch = buf_lib.sample_windows(buf, k, mcfg.batch_size, n, hist_len, train_mask, m, weights)
        loss, grads = jax.value_and_grad(lambda w: multi_step_loss(
            fit_model, ModelParams(w, norm), *batch, steps=m, unroll=mcfg.loss_unroll, carried=carried))(net)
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


def _train_ensemble(model, mcfg, state, buf, key, multi_step, own_episodes):
    one = model.member

    def member(net, best, opt_state, k):
        st = TrainState(state.params.replace(net=net), state.best.replace(net=best), opt_state, state.updates)
        return train(one, mcfg, st, buf, k, multi_step, own_episodes)

    new, metrics = jax.vmap(member)(state.params.net, state.best.net, state.opt_state,
                                    jax.random.split(key, model.ensemble))
    first = lambda tree: jax.tree.map(lambda x: x[0], tree)  # the same in every member
    norm, updates = first(new.params.norm), new.updates[0]
    metrics = {k: (v[0] if k == "held_out" else jnp.mean(v, 0)) for k, v in metrics.items()}
    return TrainState(ModelParams(new.params.net, norm), ModelParams(new.best.net, norm), new.opt_state, updates), metrics


# -- evaluation ---------------------------------------------------------------------------------


def open_loop(model: Dynamics, mp: ModelParams, hist0, actions):
    """Predict len(actions) steps ahead from a true history and recorded actions (paper Fig. 6b):
    hist0 (H, D), actions (T, A) -> predicted observations (T, D)."""
    _, pred = rollout(lambda h, a: model.step(mp, h, a), hist0, actions, lambda h, a: h[-1])
    return pred


def open_loop_error(model: Dynamics, pred, true):
    """Per-step, per-component error of predicted (T, D) vs true (T, D) observations, measured as
    the model's difference between them (angles wrapped): (T, delta_dim)."""
    return jnp.abs(jax.vmap(model.spec.delta)(true, pred))


def build(cfg) -> Dynamics:
    """The Minitaur dynamics model of a Config."""
    return Dynamics.from_config(MinitaurSpec.from_config(cfg), cfg.model)
