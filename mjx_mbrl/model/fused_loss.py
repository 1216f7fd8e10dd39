"""The multi-step loss's recursion as two Pallas kernels: the loop of `carried.carried` (the
model's own predictions fed back n times) run forward in one kernel and its adjoints run backward
in another, so that a training update is a few launches instead of ~20 per step each way.

Only the recursion is here. What does not depend on the predictions stays in XLA around it: the
first layer's share of the phases, the action and b1 for all steps (`carried.first_layer`), and
the weight gradients, each one contraction over all steps and windows. `recursion` is a
`jax.custom_vjp` whose
- forward (`_forward_kernel`, `block` windows a program, the n steps looped inside) carries the
  F frames as tiles of LANES lanes (the 14 physical components, then zeros) and saves each step's
  inputs x_t (the frames, the yaws made relative to the newest) and pre-activations pre_t;
- backward (`_backward_kernel`) runs the reverse recursion of the frames' adjoints A (F tiles):
      g_d_t  = the loss's adjoint of d_t + A_{t+1}[F-1]           (new = last + d, wrap' = 1)
      dpre_t = act'(pre_t) * (g_d_t @ w2^T);  dx_k = dpre_t @ w_phys[k]^T
      A_t[k] = dx_k + A_{t+1}[k-1]  (k >= 1: the shift),  A_t[F-1] += A_{t+1}[F-1]
               - yaw lane * sum_k dx_k[yaw]  (x[k, yaw] = wrap(yaw_k - yaw_newest))
  and writes dpre_t (the adjoint of `known`, which autodiff takes on to the first layer's other
  rows and b1) and g_d_t; XLA forms dW_phys = sum_t x_t^T dpre_t, dW2 = sum_t h_t^T g_d_t,
  db2 = sum_t g_d_t (h_t = act(pre_t), recomputed there).

Triton's terms (the kernels run as Triton on a GPU): every value a power of 2 in shape (the hidden
layer padded to one, the windows to a multiple of `block`), dots of dims >= 16, no lane slices (a
lane mask picks the yaw), the transposed weights passed in rather than transposed inside. Off a
GPU they run in Pallas' interpreter (XLA on the CPU: slow, for tests; model.loss_rollout=fused is
meant for a GPU). `interpret` None picks per lowering platform (`lax.platform_dependent`), so the
same function lowers to Triton for CUDA from a CPU-only machine (benchmarks/lower_kernels.py).
tests/test_fused_loss.py checks the loss and its gradients against the step-by-step reference.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable

import jax
import jax.numpy as jnp

from mjx_mbrl.core import obs as O
from mjx_mbrl.model.carried import Folded, Recursion, first_layer, matmul
from mjx_mbrl.model.fused import _pow2, _triton_params

LANES = 16  # a frame tile: the 14 physical components and 2 zero lanes


@dataclasses.dataclass(frozen=True)
class Kernels:
    """The kernels' static settings: the activation, the products' number type (float32,
    bfloat16 with float32 accumulation, float64 interpreted), windows a program, Triton's warps,
    interpret (None: per lowering platform)."""

    activation: Callable
    dtype: object = jnp.float32
    block: int = 16
    num_warps: int = 4
    interpret: bool | None = None


def fused_carried(fd: Folded, rec: Recursion, history0, actions, block: int = 16, num_warps: int = 4,
                  interpret: bool | None = None):
    """`carried.carried`'s predicted differences (H, P, 14) (before the yaw's wrap) from history0
    (P, F, 18), actions (P, H, A), the recursion in `recursion`'s kernels (rec.unroll unused: the
    kernels loop inside). Differentiable in fd (and history0)."""
    p, f, _ = history0.shape
    known, w_phys, _ = first_layer(fd, rec, history0, actions)
    n = known.shape[-1]
    n_pad = _pow2(max(n, 16)) - n
    block = max(16, min(_pow2(block), _pow2(p)))
    p_pad = -(-p // block) * block - p
    lanes = LANES - O.PHYSICAL.stop
    # tiles: padded hidden units see zero weights (act(0) meets zero rows of w2); padded windows
    # start from zeros, and their adjoints are zero
    known = jnp.pad(known, ((0, 0), (0, p_pad), (0, n_pad)))
    frames0 = jnp.pad(jnp.swapaxes(history0[:, :, O.PHYSICAL], 0, 1), ((0, 0), (0, p_pad), (0, lanes)))
    wp = jnp.pad(w_phys.reshape(f, O.PHYSICAL.stop, n), ((0, 0), (0, lanes), (0, n_pad)))  # (F, LANES, N')
    w2 = jnp.pad(fd.w2, ((0, n_pad), (0, lanes)))  # (N', LANES)
    b2 = jnp.pad(fd.b2, (0, lanes))[None]  # (1, LANES)
    kern = Kernels(rec.activation, rec.dtype, block, num_warps, interpret)
    d = recursion(kern, known, frames0, wp, w2, b2)
    return d[:, :p, : O.PHYSICAL.stop]


@functools.partial(jax.custom_vjp, nondiff_argnums=(0,))
def recursion(kern: Kernels, known, frames0, wp, w2, b2):
    """The carried loop on tiles: known (H, B, N) the first layer's known share, frames0 (F, B,
    LANES) the start frames (oldest first), wp (F, LANES, N) the first layer's rows on each frame,
    w2 (N, LANES), b2 (1, LANES) -> the predicted differences d (H, B, LANES). B a multiple of
    kern.block, N a power of 2."""
    return _forward(kern, known, frames0, wp, w2, b2, save=False)[0]


def _recursion_fwd(kern, known, frames0, wp, w2, b2):
    d, x, pre = _forward(kern, known, frames0, wp, w2, b2, save=True)
    return d, (x, pre, frames0, wp, w2, b2)


def _recursion_bwd(kern, res, g):
    x, pre, frames0, wp, w2, b2 = res
    dpre, g_d, d_frames0 = _backward(kern, g, pre, jnp.swapaxes(w2, 0, 1), jnp.swapaxes(wp, 1, 2))
    out = jnp.promote_types(kern.dtype, jnp.float32)
    cast = lambda v: v.astype(kern.dtype)
    # the weight gradients: one contraction each over every step and window
    d_wp = jnp.einsum("ktbc,tbn->kcn", cast(x), cast(dpre), preferred_element_type=out)
    d_w2 = jnp.einsum("tbn,tbc->nc", cast(kern.activation(pre)), cast(g_d), preferred_element_type=out)
    d_b2 = jnp.sum(g_d, (0, 1))[None]
    return (dpre.astype(pre.dtype), d_frames0.astype(frames0.dtype), d_wp.astype(wp.dtype),
            d_w2.astype(w2.dtype), d_b2.astype(b2.dtype))


recursion.defvjp(_recursion_fwd, _recursion_bwd)


def _yaw_lane(dtype):
    return (jnp.arange(LANES) == O.YAW).astype(dtype)[None]  # (1, LANES)


def _forward_kernel(known_ref, f0_ref, wp_ref, w2_ref, b2_ref, m_ref, d_ref, *saved, activation, dtype):
    horizon, n_frames = known_ref.shape[0], f0_ref.shape[0]
    dot = matmul(dtype)
    yaw = m_ref[...] > 0.5  # (1, LANES)
    w2, b2 = w2_ref[...], b2_ref[...]

    def body(t, frames):
        # x: each frame, its yaw relative to the newest frame's (elementwise on the tile, then picked)
        x = tuple(jnp.where(yaw, O.wrap(fr - frames[-1]), fr) for fr in frames)
        pre = known_ref[t]
        for k in range(n_frames):  # frame k's weights loaded from the ref, a (LANES, N) tile at a time
            pre = pre + dot(x[k], wp_ref[k])
        d = dot(activation(pre), w2) + b2
        d_ref[t] = d
        if saved:
            x_ref, pre_ref = saved
            for k in range(n_frames):
                x_ref[k, t] = x[k]
            pre_ref[t] = pre
        new = frames[-1] + d
        return frames[1:] + (jnp.where(yaw, O.wrap(new), new),)

    jax.lax.fori_loop(0, horizon, body, tuple(f0_ref[k] for k in range(n_frames)))


def _backward_kernel(g_ref, pre_ref, w2t_ref, wpt_ref, m_ref, dpre_ref, gd_ref, df0_ref, *, activation, dtype):
    horizon, n_frames = g_ref.shape[0], wpt_ref.shape[0]
    dot = matmul(dtype)
    yaw = m_ref[...]  # (1, LANES) 1 on the yaw lane
    w2t = w2t_ref[...]

    def body(i, adj):  # adj: the adjoints of the frames after step t (F tiles)
        t = horizon - 1 - i
        g_d = g_ref[t] + adj[-1]  # new = frames[-1] + d, its yaw wrapped (derivative 1)
        gd_ref[t] = g_d
        dpre = jax.vjp(activation, pre_ref[t])[1](dot(g_d, w2t))[0]
        dpre_ref[t] = dpre
        dx = [dot(dpre, wpt_ref[k]) for k in range(n_frames)]
        # x[k, yaw] = wrap(yaw_k - yaw_newest): +dx_k to frame k's yaw (in dx_k), -sum_k to the newest's
        yaw_sum = sum(jnp.sum(v * yaw, axis=1, keepdims=True) for v in dx)  # (block, 1)
        out = [dx[0]] + [dx[k] + adj[k - 1] for k in range(1, n_frames)]
        out[-1] = out[-1] + adj[-1] - yaw_sum * yaw
        return tuple(out)

    zero = jnp.zeros(g_ref.shape[1:], g_ref.dtype)
    adj = jax.lax.fori_loop(0, horizon, body, (zero,) * n_frames)
    for k in range(n_frames):
        df0_ref[k] = adj[k]


def _forward(kern: Kernels, known, frames0, wp, w2, b2, save: bool):
    """The forward kernel: (d (H, B, LANES),) and, with `save`, x (F, H, B, LANES) and pre (H, B, N)."""
    from jax.experimental import pallas as pl

    horizon, b, n = known.shape
    f, blk = frames0.shape[0], kern.block
    mask = _yaw_lane(known.dtype)
    full = lambda x: pl.BlockSpec(x.shape, lambda i, nd=x.ndim: (0,) * nd)
    seq = lambda w: pl.BlockSpec((horizon, blk, w), lambda i: (0, i, 0))
    shape = lambda *s: jax.ShapeDtypeStruct(s, known.dtype)
    out_shape, out_specs = [shape(horizon, b, LANES)], [seq(LANES)]
    if save:
        out_shape += [shape(f, horizon, b, LANES), shape(horizon, b, n)]
        out_specs += [pl.BlockSpec((f, horizon, blk, LANES), lambda i: (0, 0, i, 0)), seq(n)]
    args = (known, frames0, wp, w2, b2, mask)
    in_specs = [seq(n), pl.BlockSpec((f, blk, LANES), lambda i: (0, i, 0))] + [full(w) for w in args[2:]]
    call = functools.partial(_call, functools.partial(_forward_kernel, activation=kern.activation, dtype=kern.dtype),
                             kern, dict(out_shape=tuple(out_shape), grid=(b // blk,), in_specs=in_specs,
                                        out_specs=tuple(out_specs)))
    return _on_platform(call, kern.interpret, *args)


def _backward(kern: Kernels, g, pre, w2t, wpt):
    """The backward kernel: g (H, B, LANES) the loss's adjoint of d, pre (H, B, N), w2t (LANES, N),
    wpt (F, N, LANES) -> (dpre (H, B, N), the total adjoint of d (H, B, LANES), that of frames0
    (F, B, LANES))."""
    from jax.experimental import pallas as pl

    horizon, b, n = pre.shape
    f, blk = wpt.shape[0], kern.block
    g = g.astype(pre.dtype)
    mask = _yaw_lane(pre.dtype)
    full = lambda x: pl.BlockSpec(x.shape, lambda i, nd=x.ndim: (0,) * nd)
    seq = lambda w: pl.BlockSpec((horizon, blk, w), lambda i: (0, i, 0))
    shape = lambda *s: jax.ShapeDtypeStruct(s, pre.dtype)
    args = (g, pre, w2t, wpt, mask)
    call = functools.partial(
        _call, functools.partial(_backward_kernel, activation=kern.activation, dtype=kern.dtype), kern,
        dict(out_shape=(shape(horizon, b, n), shape(horizon, b, LANES), shape(f, b, LANES)), grid=(b // blk,),
             in_specs=[seq(LANES), seq(n)] + [full(w) for w in args[2:]],
             out_specs=(seq(n), seq(LANES), pl.BlockSpec((f, blk, LANES), lambda i: (0, i, 0)))))
    return _on_platform(call, kern.interpret, *args)


def _call(kernel, kern: Kernels, spec: dict, *args, interpret: bool):
    from jax.experimental import pallas as pl

    kw = {} if interpret else {"compiler_params": _triton_params(kern.num_warps)}
    return pl.pallas_call(kernel, interpret=interpret, **spec, **kw)(*args)


def _on_platform(call, interpret, *args):
    """`call` as Triton where the computation is lowered for a GPU, in the interpreter elsewhere
    (`interpret` None), or as `interpret` says."""
    if interpret is not None:
        return call(*args, interpret=interpret)
    return jax.lax.platform_dependent(*args, cuda=functools.partial(call, interpret=False),
                                      rocm=functools.partial(call, interpret=False),
                                      default=functools.partial(call, interpret=True))
