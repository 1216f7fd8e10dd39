"""The carried rollout: a one-hidden-layer Minitaur model rolled out in
XLA with the part of its first layer that does not depend on its own predictions computed for all
steps before the loop. The TG phases advance by the clipped actions alone, so every step's phase
features (sin and cos of each frame's phases) and its action are known up front; their share of
the first layer is one matrix product over all sequences and steps, and the loop carries only the
frames' 14 physical components. What `Dynamics.step` computes, rearranged (the normaliser folded
into the weights). The planner runs it off a GPU (`fused.model_rollout(kernel="scan")`,
cem.rollout=fused) and the multi-step loss when model.loss_rollout=carried (loss_rollout=fused:
its loop as Pallas kernels, fused_loss.py); tests/test_fused.py, tests/test_dynamics.py and
tests/test_fused_loss.py check them against the step-by-step reference.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.rollout import rollout


def matmul(dtype):
    out = jnp.promote_types(dtype, jnp.float32)  # bfloat16 products accumulate in float32

    def dot(x, w):
        return jnp.dot(x.astype(dtype), w.astype(dtype), preferred_element_type=out)
    return dot


@struct.dataclass
class Folded:
    """A one-hidden-layer model with its normaliser folded into the weights, inputs in the model's
    own feature order (MinitaurSpec.features): the carried rollout's layout."""

    w1: jax.Array  # (in, N)
    b1: jax.Array  # (N,)
    w2: jax.Array  # (N, 14) into the physical components (y_std folded)
    b2: jax.Array  # (14,)


def fold(mp, dtype=jnp.float32) -> Folded:
    (d0, d1) = (mp.net["params"]["Dense_0"], mp.net["params"]["Dense_1"])
    w1 = d0["kernel"] / mp.norm.x_std[:, None]
    b1 = d0["bias"] - (mp.norm.x_mean / mp.norm.x_std) @ d0["kernel"]
    return Folded(w1.astype(dtype), b1, (d1["kernel"] * mp.norm.y_std[None]).astype(dtype),
                  d1["bias"] * mp.norm.y_std + mp.norm.y_mean)


@dataclasses.dataclass(frozen=True)
class Recursion:
    """How a carried rollout runs (static): the model's spec (MinitaurSpec), its activation, the
    products' number type and the scan's unroll."""

    spec: Any
    activation: Callable
    dtype: Any = jnp.float32
    unroll: int = 1


def rollout_carried(fd: Folded, rec: Recursion, history0, samples):
    """The planner's rollout: one history0 (F, 18) for all samples (P, H, A) -> the new
    observations (H, P, 18). A step is one product per layer on (P, F * 14) plus the passes that
    write the next frame (the yaws relative to the newest, the wrap); benchmarks/plan_parts.py times it."""
    p = samples.shape[0]
    phys, _, ph = carried(fd, rec, jnp.broadcast_to(history0, (p,) + history0.shape), samples)
    return jnp.concatenate([phys, ph], -1)


def first_layer(fd: Folded, rec: Recursion, history0, actions):
    """The first layer's share that does not depend on the model's predictions, for all steps at
    once: history0 (P, F, 18), actions (P, H, A) -> (known (H, P, N): the phases' sin and cos, the
    clipped action and b1 at every step; w_phys (F * 14, N): the rows the frames' physical
    components meet, frame k's at k * 14, its yaw relative to the newest frame; the phases (H, P, 4)
    after each step)."""
    spec, dtype = rec.spec, rec.dtype
    f, horizon = history0.shape[1], actions.shape[1]
    n_phys = O.PHYSICAL.stop
    a = spec._clip(jnp.swapaxes(actions, 0, 1))  # (H, P, A): time-major, as the loop reads it
    hist = jnp.swapaxes(history0, 0, 1)  # (F, P, 18)
    # the phases of every frame a step sees: the history's, then those after steps 1..H-1
    ph = jnp.mod(hist[-1, :, O.PHASES] + jnp.cumsum(a[..., 8:12] * spec.control_dt, 0), O.TWO_PI)  # (H, P, 4)
    seen = jnp.concatenate([hist[..., O.PHASES], ph[:-1]], 0)  # (F + H - 1, P, 4)
    trig = jnp.concatenate([jnp.sin(seen), jnp.cos(seen)], -1)
    windows = jnp.concatenate([trig[k:k + horizon] for k in range(f)] + [a], -1)  # (H, P, F * 8 + A)
    # the first layer's rows of a frame k: its 22 features at k * 22 (physical 0..13, sin, cos)
    rows = lambda lo, hi: jnp.concatenate([fd.w1[k * 22 + lo:k * 22 + hi] for k in range(f)], 0)
    known = matmul(dtype)(windows, jnp.concatenate([rows(n_phys, 22), fd.w1[f * 22:]], 0)) + fd.b1  # (H, P, N)
    return known, rows(0, n_phys), ph


def carried(fd: Folded, rec: Recursion, history0, actions):
    """`rollout_carried` from one history per sequence: history0 (P, F, 18), actions (P, H, A) ->
    (the predicted physical components (H, P, 14), the predicted differences that made them
    (H, P, 14), before the yaw's wrap, and the phases (H, P, 4)): the multi-step loss's rollout.
    fused_loss.fused_carried runs the same loop as Pallas kernels (forward and backward)."""
    activation, dtype, unroll = rec.activation, rec.dtype, rec.unroll
    p, f, _ = history0.shape
    n_phys = O.PHYSICAL.stop
    dot = matmul(dtype)
    known, w_phys, ph = first_layer(fd, rec, history0, actions)

    def step(carry, known_t):  # frames (P, F, 14), their yaws absolute
        frames, _ = carry
        rel = O.wrap(frames[:, :, O.YAW] - frames[:, -1:, O.YAW])
        x = frames.at[:, :, O.YAW].set(rel).reshape(p, f * n_phys)
        d = dot(activation(known_t + dot(x, w_phys)), fd.w2) + fd.b2
        new = frames[:, -1] + d
        new = new.at[:, O.YAW].set(O.wrap(new[:, O.YAW]))
        return jnp.concatenate([frames[:, 1:], new[:, None]], 1), d

    frames0 = history0[:, :, O.PHYSICAL]
    phys, d = rollout(step, (frames0, jnp.zeros((p, n_phys), frames0.dtype)), known,
                      lambda s, _: (s[0][:, -1], s[1]), unroll)[1]
    return phys, d, ph
