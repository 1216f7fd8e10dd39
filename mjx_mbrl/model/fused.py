"""The planner's model rollouts fused into one kernel.

A CEM iteration rolls P action sequences of H steps through the learned model. Run as XLA ops,
each of the H steps is a handful of small kernels (features, two matrix products, the next
observation), so on a GPU one plan (5 x 75 dependent steps) costs launches, not arithmetic. Here
the model is re-laid out once per plan (`pack`) so that one step is six small matrix products on
fixed-width tiles, and the whole H-step loop runs inside one Pallas kernel per block of samples
(`rollout_pallas`; Triton on a GPU, Pallas' interpreter elsewhere). Off a GPU,
`carried.rollout_carried` runs the same arithmetic in the package's one rollout primitive (XLA).

The packed step computes exactly what `Dynamics.step` computes for `MinitaurSpec`, rearranged:
- the normaliser is folded into the weights (x -> (x - m) / s, y -> m + s y);
- a frame is one 32-wide tile: the 18 observation components and a copy of the 4 phases at
  18..21, so that sin (14..17) and cos (18..21) of the phases come out of one elementwise pass
  and the frame's 22 features meet their rows of the first layer in one product per frame;
- the yaw relative to the newest frame (the one feature that mixes frames) is an outer product.
The reference is the XLA path of `cem.CEM` with `Dynamics.step`; tests/test_fused.py checks the
Pallas kernel (interpreted) and the carried rollout against it (same predictions, returns and elites on the same noise).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.core import obs as O
from mjx_mbrl.model.carried import Recursion, fold, matmul, rollout_carried
from mjx_mbrl.model.network import _ACT, carried_unsupported

WIDTH = 32  # lanes of a frame tile (18 observation components + 4 phase copies + padding)
ACT = 16  # lanes of an action tile (12)
COS = slice(18, 22)  # where the phase copy sits in a frame tile


@struct.dataclass
class Packed:
    """A one-hidden-layer model laid out for the fused step (hidden padded to a power of 2)."""

    frame_w: jax.Array  # (F, WIDTH, N) first layer on frame k's tile (normaliser folded)
    yaw_w: jax.Array  # (F, 1, N) first layer on frame k's yaw relative to the newest frame
    act_w: jax.Array  # (ACT, N) first layer on the clipped action
    b1: jax.Array  # (1, N)
    w2: jax.Array  # (N, WIDTH) second layer into the observation's physical lanes (y_std folded)
    b2: jax.Array  # (1, WIDTH)
    masks: jax.Array  # (4, 1, WIDTH) lanes: 0 yaw, 1 phases (sin), 2 phase copies (cos), 3 zero


def _pow2(n: int) -> int:
    return 1 << max(0, (n - 1).bit_length())


def pack(model, mp, dtype=jnp.float32, act_width: int = ACT) -> Packed:
    """Lay out `mp` (ModelParams of a one-hidden-layer Minitaur model) for the fused step, the
    action in the first 12 of `act_width` lanes (the rest meet zero rows)."""
    spec, hist = model.spec, model.spec.history
    (d0, d1) = (mp.net["params"]["Dense_0"], mp.net["params"]["Dense_1"])
    w1 = d0["kernel"] / mp.norm.x_std[:, None]  # (in, n)
    b1 = d0["bias"] - (mp.norm.x_mean / mp.norm.x_std) @ d0["kernel"]
    n = w1.shape[1]
    pad = _pow2(max(n, 16)) - n
    # feature order per frame (MinitaurSpec.features): vel 3, roll, pitch, yaw_rel, motors 8, sin 4, cos 4
    # a frame's 22 features sit in the lanes of the same index, but for yaw_rel (feature 5)
    per_frame = w1[: hist * 22].reshape(hist, 22, n)
    frame_w = jnp.zeros((hist, WIDTH, n)).at[:, :22].set(per_frame).at[:, O.YAW].set(0.0)
    yaw_w = per_frame[:, O.YAW][:, None]
    act_w = jnp.zeros((act_width, n)).at[: spec.act_dim].set(w1[hist * 22:])
    w2 = jnp.zeros((n, WIDTH)).at[:, O.PHYSICAL].set(d1["kernel"] * mp.norm.y_std[None])
    b2 = jnp.zeros((1, WIDTH)).at[0, O.PHYSICAL].set(d1["bias"] * mp.norm.y_std + mp.norm.y_mean)
    lane = jnp.arange(WIDTH)
    masks = jnp.stack([lane == O.YAW, (lane >= 14) & (lane < 18), (lane >= 18) & (lane < 22),
                       jnp.zeros(WIDTH, bool)]).astype(jnp.float32)[:, None]
    padn = lambda x, ax: jnp.pad(x, [(0, pad if a == ax else 0) for a in range(x.ndim)])
    return Packed(padn(frame_w, 2).astype(dtype), padn(yaw_w, 2).astype(dtype), padn(act_w, 1).astype(dtype),
                  padn(b1[None], 1), padn(w2, 0).astype(dtype), b2, masks)


def frame_tiles(history):
    """(..., F, 18) observations -> (..., F, WIDTH) frame tiles."""
    pad = jnp.zeros(history.shape[:-1] + (WIDTH - O.DIM - 4,), history.dtype)
    return jnp.concatenate([history, history[..., O.PHASES], pad], -1)


def action_tiles(spec, actions):
    """Actions (..., 12) -> (clipped action tile (..., ACT), phase increment tile (..., WIDTH)):
    the spec's clip, and omega dt added to both the phases and their copies."""
    a = spec._clip(actions)
    inc = a[..., 8:12] * spec.control_dt
    zeros = lambda k: jnp.zeros(a.shape[:-1] + (k,), a.dtype)
    return (jnp.concatenate([a, zeros(ACT - a.shape[-1])], -1),
            jnp.concatenate([zeros(14), inc, inc, zeros(WIDTH - 22)], -1))


def step(pk: Packed, frames, a, inc, activation, dot, chunk: int | None = None):
    """One model step on tiles: frames, a tuple of F (B, WIDTH) oldest first; a (B, ACT); inc
    (B, WIDTH). Returns the new frame (B, WIDTH). `dot(x, w)`: the matrix product to use. `chunk`:
    the hidden layer in slices of that many units, each slice's weights loaded from pk's refs
    when it is needed (a (B, chunk) pre-activation at a time instead of (B, N))."""
    yaw_m, sin_m, cos_m = (pk.masks[i] > 0.5 for i in range(3))
    yaw = [jnp.sum(f * pk.masks[0], axis=1, keepdims=True) for f in frames]
    tiles = [jnp.where(sin_m, jnp.sin(f), jnp.where(cos_m, jnp.cos(f), jnp.where(yaw_m, 0.0, f))) for f in frames]
    n = pk.b1.shape[-1]
    y = None
    for c0 in range(0, n, chunk or n):
        def cut(x, k=None, rows=False):  # the slice's weights (all of them without a chunk)
            if not chunk:
                return x if k is None else x[k]
            s = slice(c0, c0 + chunk)
            return x[s, :] if rows else x[:, s] if k is None else x[k, :, s]
        pre = cut(pk.b1) + dot(a, cut(pk.act_w))
        for k, tile in enumerate(tiles):
            pre = pre + dot(tile, cut(pk.frame_w, k)) + O.wrap(yaw[k] - yaw[-1]) * cut(pk.yaw_w, k).astype(jnp.float32)
        part = dot(activation(pre), cut(pk.w2, rows=True))
        y = part if y is None else y + part
    raw = frames[-1] + (pk.b2 + y) + inc
    return jnp.where(yaw_m, O.wrap(raw), jnp.where(sin_m | cos_m, jnp.mod(raw, O.TWO_PI), raw))


def _kernel(h_ref, a_ref, inc_ref, fw_ref, yw_ref, aw_ref, b1_ref, w2_ref, b2_ref, m_ref, o_ref, *,
            activation, dtype, n_frames):
    block, horizon = a_ref.shape[1], a_ref.shape[0]
    # the stacked weights stay refs: step() indexes them, which loads one (WIDTH, N) tile at a time
    pk = Packed(fw_ref, yw_ref, aw_ref[...], b1_ref[...], w2_ref[...], b2_ref[...], m_ref)
    start = tuple(jnp.zeros((block, WIDTH), jnp.float32) + h_ref[k] for k in range(n_frames))

    def body(t, fr):
        new = step(pk, fr, a_ref[t], inc_ref[t], activation, matmul(dtype))
        o_ref[t] = new
        return fr[1:] + (new,)

    jax.lax.fori_loop(0, horizon, body, start)


def rollout_pallas(pk: Packed, frames0, a, inc, activation, dtype=jnp.float32, block: int = 16,
                   interpret: bool | None = None, num_warps: int = 4):
    """As `rollout_scan`, with the H-step loop inside one Pallas kernel per `block` samples (the
    population is padded up to a multiple of it; a power of 2, at least 16)."""
    from jax.experimental import pallas as pl

    horizon, p = a.shape[:2]
    block = max(16, min(_pow2(block), _pow2(p)))
    padded = -(-p // block) * block
    a = jnp.pad(a, ((0, 0), (0, padded - p), (0, 0)))
    inc = jnp.pad(inc, ((0, 0), (0, padded - p), (0, 0)))
    if interpret is None:
        interpret = jax.default_backend() != "gpu"
    full = lambda x: pl.BlockSpec(x.shape, lambda i, n=x.ndim: (0,) * n)
    seq = lambda w: pl.BlockSpec((horizon, block, w), lambda i: (0, i, 0))
    weights = (pk.frame_w, pk.yaw_w, pk.act_w, pk.b1, pk.w2, pk.b2, pk.masks)
    h = frames0[:, None, :]
    kw = {} if interpret else {"compiler_params": _triton_params(num_warps)}
    out = pl.pallas_call(
        functools.partial(_kernel, activation=activation, dtype=dtype, n_frames=frames0.shape[0]),
        out_shape=jax.ShapeDtypeStruct((horizon, padded, WIDTH), jnp.float32),
        grid=(padded // block,),
        in_specs=[full(h), seq(ACT), seq(WIDTH)] + [full(w) for w in weights],
        out_specs=seq(WIDTH), interpret=interpret, **kw,
    )(h, a, inc, *weights)
    return out[:, :p]


# The second design: a CEM iteration's sampling and rollout in one kernel. An
# action tile is WIDTH lanes: the 12 actions at 0..11 and copies of the 4 phase rates at 14..17 and
# 18..21, so the phase increment is the tile itself masked (no lane shuffle) and one elementwise
# pass draws, clips and feeds a sample. The kernel takes the iteration's raw N(0, 1) draw u (time
# first, as cem.correlated_noise draws it) and runs the noise's recurrence (Eq. 3) in its own time
# loop; the model's weights are loaded once per program, before the loop, not once a step.
_LANE_SRC = tuple(list(range(12)) + [-1, -1] + list(range(8, 12)) * 2 + [-1] * (WIDTH - 22))


def action_lanes(x):
    """(..., 12) -> (..., WIDTH) in the sampling kernel's action layout (empty lanes zero)."""
    src = jnp.asarray(_LANE_SRC)
    return jnp.where(src >= 0, jnp.take(x, jnp.maximum(src, 0), axis=-1), 0.0)


def load_packed(fw_ref, yw_ref, aw_ref, b1_ref, w2_ref, b2_ref, m_ref, n_frames: int, resident: bool,
                chunk: int | None) -> Packed:
    """Inside a kernel, the model as `step` takes it from its refs: with `chunk` every weight stays
    a ref, loaded a slice at a time inside the step; else loaded here, once a program (`resident`),
    or the frame weights left as refs, loaded every step."""
    masks = tuple(m_ref[i] for i in range(4))
    if chunk:
        return Packed(fw_ref, yw_ref, aw_ref, b1_ref, w2_ref, b2_ref[...], masks)
    per_frame = (lambda r: tuple(r[k] for k in range(n_frames))) if resident else (lambda r: r)
    return Packed(per_frame(fw_ref), per_frame(yw_ref), aw_ref[...], b1_ref[...], w2_ref[...], b2_ref[...], masks)


def draw(t, n, u, mu_t, sig_t, gamma, scale, low, high):
    """One step of the sampling inside a kernel: the noise's recurrence (paper Eq. 3) from the raw
    N(0, 1) draw u (n_0 = u_0, n_t = gamma n_{t-1} + sqrt(1 - gamma^2) u_t), then the sample
    clip(mu + sigma n) to the planner's bounds -> (n, a)."""
    n = jnp.where(t == 0, u, gamma * n + scale * u)
    return n, jnp.clip(mu_t + sig_t * n, low, high)


def _sample_kernel(h_ref, mu_ref, sig_ref, u_ref, g_ref, lim_ref, fw_ref, yw_ref, aw_ref, b1_ref, w2_ref, b2_ref,
                   m_ref, a_ref, o_ref, *, activation, dtype, n_frames, dt, resident, chunk):
    block, horizon = u_ref.shape[1], u_ref.shape[0]
    pk = load_packed(fw_ref, yw_ref, aw_ref, b1_ref, w2_ref, b2_ref, m_ref, n_frames, resident, chunk)
    gamma, scale = g_ref[0], g_ref[1]
    low, high, m_low, m_high = (lim_ref[i] for i in range(4))
    phase = (pk.masks[1] + pk.masks[2]) * dt
    start = tuple(jnp.zeros((block, WIDTH), jnp.float32) + h_ref[k] for k in range(n_frames))

    def body(t, carry):
        fr, n = carry
        n, a = draw(t, n, u_ref[t], mu_ref[t], sig_ref[t], gamma, scale, low, high)
        a_ref[t] = a
        a_model = jnp.clip(a, m_low, m_high)
        new = step(pk, fr, a_model, a_model * phase, activation, matmul(dtype), chunk)
        o_ref[t] = new
        return fr[1:] + (new,), n

    jax.lax.fori_loop(0, horizon, body, (start, jnp.zeros((block, WIDTH), jnp.float32)))


def sample_rollout_pallas(pk: Packed, frames0, mu, sigma, u, gamma, limits, dt, activation, dtype=jnp.float32,
                          block: int = 64, interpret: bool | None = None, num_warps: int = 4,
                          resident: bool = True, chunk: int | None = None):
    """One CEM iteration's samples and their rollout in one kernel, `block` samples a program.
    frames0 (F, WIDTH) frame tiles; mu, sigma (H, WIDTH) and limits (4, WIDTH: the planner's low
    and high, the model's) in the action layout; u (H, P, WIDTH) the raw draw in it; gamma ().
    Returns (the clipped samples (H, P, WIDTH), the predicted frames (H, P, WIDTH)). `resident`
    False: the first layer's frame weights are loaded every step, as in `rollout_pallas`; `chunk`
    (a power of 2 dividing the padded hidden width): the hidden layer a slice at a time (`step`)."""
    from jax.experimental import pallas as pl

    horizon, p = u.shape[:2]
    block = max(16, min(_pow2(block), _pow2(p)))
    padded = -(-p // block) * block
    u = jnp.pad(u, ((0, 0), (0, padded - p), (0, 0)))
    if interpret is None:
        interpret = jax.default_backend() != "gpu"
    g = jnp.stack([gamma, jnp.sqrt(1.0 - gamma**2)]).astype(jnp.float32)
    g = jnp.broadcast_to(g[:, None, None], (2, 1, WIDTH))
    full = lambda x: pl.BlockSpec(x.shape, lambda i, n=x.ndim: (0,) * n)
    seq = pl.BlockSpec((horizon, block, WIDTH), lambda i: (0, i, 0))
    small = (frames0[:, None, :], mu[:, None, :], sigma[:, None, :])
    weights = (g, limits[:, None, :], pk.frame_w, pk.yaw_w, pk.act_w, pk.b1, pk.w2, pk.b2, pk.masks)
    kw = {} if interpret else {"compiler_params": _triton_params(num_warps)}
    shape = jax.ShapeDtypeStruct((horizon, padded, WIDTH), jnp.float32)
    a, out = pl.pallas_call(
        functools.partial(_sample_kernel, activation=activation, dtype=dtype, n_frames=frames0.shape[0], dt=dt,
                          resident=resident, chunk=chunk),
        out_shape=(shape, shape), grid=(padded // block,),
        in_specs=[full(x) for x in small] + [seq] + [full(w) for w in weights],
        out_specs=(seq, seq), interpret=interpret, **kw,
    )(*small, u, *weights)
    return a[:, :p], out[:, :p]


def _triton_params(num_warps: int):
    from jax.experimental.pallas import triton as plt

    return plt.CompilerParams(num_warps=num_warps, num_stages=1)


def model_rollout(model, mp, kernel: str = "pallas", dtype=jnp.float32, block: int = 16, unroll: int = 1):
    """A batched rollout for `cem.CEM(..., rollout=...)`: (ModelState, samples (P, H, A)) -> the
    model states after each step, leaves (P, H, ...), as `Dynamics.step` would give them (the
    state: anything with .history (F, 18) and .t, such as controllers.ModelState). An ensemble of
    one hidden layer runs as its members' mean, one network of their summed width
    (`Dynamics.merged`). `unroll`: the carried rollout's scan unrolling (kernel "scan")."""
    model, mp = model.merged(mp)  # an ensemble of one hidden layer: its members' mean as one network
    why = carried_unsupported(model)
    if why:
        raise ValueError(f"the fused rollout cannot run this model: {why}")
    act = _ACT[model.activation]
    if kernel == "scan":
        fd = fold(mp, dtype)
        run = lambda h, samples: rollout_carried(fd, Recursion(model.spec, act, dtype, unroll), h, samples)
    else:
        pk = pack(model, mp, dtype)

        def run(h, samples):
            a, inc = action_tiles(model.spec, jnp.swapaxes(samples, 0, 1))
            return rollout_pallas(pk, frame_tiles(h), a, inc, act, dtype=dtype, block=block)[..., : O.DIM]

    def batch(state, samples):
        return _states(state, run(state.history[-model.spec.history:], samples))

    return batch


def _states(state, out):
    """The model states after each predicted observation out (H, P, 18): leaves (P, H, ...), the
    history shifted along (it may keep more observations than the model sees)."""
    seq = jnp.concatenate([jnp.broadcast_to(state.history, (out.shape[1],) + state.history.shape),
                           jnp.swapaxes(out, 0, 1)], 1)  # (P, F + H, 18)
    f, horizon = state.history.shape[0], out.shape[0]
    windows = seq[:, jnp.arange(horizon)[:, None] + 1 + jnp.arange(f)[None]]  # (P, H, F, 18)
    t = state.t + 1 + jnp.arange(horizon)
    return state.replace(history=windows, t=jnp.broadcast_to(t, windows.shape[:2]))


def model_sampler(model, mp, dtype=jnp.float32, block: int = 64, interpret: bool | None = None,
                  chunk: int | None = None):
    """The second design's CEM hook (`cem.CEM(..., sample_rollout=...)`): (ModelState, mu, sigma
    (H, A), u (H, P, A) the iteration's raw draw, gamma, low, high (A,)) -> (the clipped samples
    (P, H, A), the model states after each step, leaves (P, H, ...)), drawn and rolled out in one
    Pallas kernel (`sample_rollout_pallas`). Ensembles of one hidden layer as in `model_rollout`."""
    model, mp = model.merged(mp)
    why = carried_unsupported(model)
    if why:
        raise ValueError(f"the fused sampler cannot run this model: {why}")
    act, spec = _ACT[model.activation], model.spec
    pk = pack(model, mp, dtype, act_width=WIDTH)
    m_low, m_high = jnp.asarray(spec.action_low), jnp.asarray(spec.action_high)

    def sample(state, mu, sigma, u, gamma, low, high):
        limits = action_lanes(jnp.stack([low, high, m_low, m_high]).astype(jnp.float32))
        a, out = sample_rollout_pallas(pk, frame_tiles(state.history[-spec.history:]), action_lanes(mu),
                                       action_lanes(sigma), action_lanes(u), gamma, limits, spec.control_dt, act,
                                       dtype, block, interpret, chunk=chunk)
        return jnp.swapaxes(a[..., : spec.act_dim], 0, 1), _states(state, out[..., : O.DIM])

    return sample
