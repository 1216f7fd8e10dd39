"""The learned dynamics model's network: an MLP predicting the state difference
and its normaliser, for one kind of observation (a Spec); open-loop prediction through it. Its
losses are in losses.py, its training in training.py (as Brax splits networks / losses / train).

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
from flax import struct

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import ModelConfig
from mjx_mbrl.core.rollout import rollout
from mjx_mbrl.sim import tg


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


def carried_unsupported(model) -> str | None:
    """Why the carried rollout (model/carried.py) and the fused kernels built on its layout cannot
    run this model (None if they can)."""
    if not isinstance(model.spec, MinitaurSpec):
        return "it needs the Minitaur's observation layout"
    if len(model.hidden) != 1:
        return f"it runs models of one hidden layer, not {len(model.hidden)}"
    return None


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
