"""A whole CEM plan (paper Sec. 3.2, Eq. 3-4) in one Pallas kernel: cem.rollout=fused_plan.

`fused.sample_rollout_pallas` runs one kernel per CEM iteration and leaves the rewards, the elite
selection and the new distribution to XLA between kernels. Here one program runs the whole plan,
so a plan is one launch: `iterations` (the knob, traced) times
  1. the population in blocks of `block` samples, one block after another: each block's samples
     drawn from the iteration's raw N(0, 1) draw with the noise's recurrence (Eq. 3), clipped,
     rolled out through the model (`fused.step`) and rewarded step by step (the tracking tasks'
     reward on the newest predicted observation, over the horizon knob's steps); the samples and
     returns go to scratch outputs;
  2. the elites without a sort: a sample's rank is the number of samples with a larger return plus
     the number with an equal return and a lower index (lax.top_k's order), counted in (tile, tile)
     comparison tiles; elites are the ranks below `elites`;
  3. the elites' mean and std (floored) per step, the best sample (rank 0) and its return, the mean
     elite return, which the next iteration samples from.
Vmapped plans become the kernel's grid (pallas_call's batching rule): one program per plan.

Triton's constraints shape the code: every value's shape is a power of 2 (the population is
padded to whole tiles, padded samples return -inf and so are never elected; the horizon is only
ever a ref's leading dimension, indexed by a scalar), no lane slices (lanes are picked by masks).
The kernel's phases communicate through global memory (the scratch outputs and the distribution),
so on a GPU a barrier separates them. The reference is `cem.CEM.plan` with the XLA rollout and the
same raw draws (tests/test_fused_plan.py, the kernel interpreted).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from mjx_mbrl.core import obs as O
from mjx_mbrl.core import tasks
from mjx_mbrl.core.config import TaskConfig
from mjx_mbrl.model import fused
from mjx_mbrl.model.carried import matmul
from mjx_mbrl.model.fused import WIDTH, Packed
from mjx_mbrl.model.network import _ACT, carried_unsupported


@dataclasses.dataclass(frozen=True)
class Kernel:
    """The static settings of the whole-plan kernel."""

    activation: Callable
    population: int
    elites: int
    dt: float  # the model's control step (s): the phase increments
    dtype: Any = jnp.float32  # the matrix products' (float32 accumulation)
    block: int = 16  # samples a block of the rollout (a power of 2 >= 16)
    tile: int = 64  # samples a side of the ranking's comparison tiles and the statistics' tiles
    resident: bool = True  # the model's weights loaded once a block, before its time loop
    chunk: int | None = None  # the hidden layer a slice at a time (`fused.step`)
    interpret: bool = False
    num_warps: int = 4

    @property
    def slots(self) -> int:
        """The population padded to whole blocks and whole tiles (both powers of 2)."""
        unit = max(self.block, self.tile)
        return -(-self.population // unit) * unit

    @property
    def tiles(self) -> int:
        return -(-self.population // self.tile)


class _Refs(NamedTuple):
    """The kernel's refs, in pallas_call's order: inputs, then outputs."""

    scalars: Any  # (2,) float32: gamma, sqrt(1 - gamma^2)
    knobs: Any  # (2,) int32: the horizon and iterations knobs
    frames: Any  # (F, 1, WIDTH) the start's frame tiles
    mu0: Any  # (H, 1, WIDTH) the warm start, in the action layout (fused.action_lanes)
    sigma0: Any  # (H, 1, WIDTH)
    u: Any  # (I, H, blocks x block, WIDTH) the raw draws
    v_des: Any  # (H,) the desired forward speed after each step
    limits: Any  # (5, 1, WIDTH): planner low, high, the model's low, high, the std floor
    reward: Any  # (3, 1, WIDTH) lane masks: forward velocity, yaw, roll and pitch
    fw: Any  # the packed model (fused.Packed's fields)
    yw: Any
    aw: Any
    b1: Any
    w2: Any
    b2: Any
    masks: Any
    mean: Any  # out (H, 1, WIDTH) the distribution, updated each iteration
    std: Any
    best: Any  # out (H, 1, WIDTH) the best sample seen
    top: Any  # out (1,) its return
    elite_returns: Any  # out (I,) the mean elite return per iteration (unwritten past the knob)
    samples: Any  # scratch out (H, slots, WIDTH) this iteration's samples
    returns: Any  # scratch out (slots,); -inf past the population
    rank: Any  # scratch out (slots,) int32


def _reward(r: _Refs, frame, v_des, yaw_scale: float):
    """(B, WIDTH) predicted frames -> (B,): tasks.tracking_terms on them, term by term in its order."""
    pick = lambda f, m: jnp.sum(f * r.reward[m], axis=1)
    speed = -jnp.abs(pick(frame, 0) - v_des)
    yaw = -tasks.YAW_WEIGHT * jnp.abs(pick(frame, 1) * yaw_scale)
    tilt = -tasks.TILT_WEIGHT * pick(frame * frame, 2)
    return speed + yaw + tilt


def _draw_block(r: _Refs, k: Kernel, i, b, yaw_scale: float):
    """Block b of iteration i: draw its samples, roll them out over the horizon knob's steps (the
    rest are only drawn: they earn nothing), write samples and returns."""
    pk = fused.load_packed(r.fw, r.yw, r.aw, r.b1, r.w2, r.b2, r.masks, r.frames.shape[0], k.resident, k.chunk)
    rows = pl.ds(b * k.block, k.block)
    gamma, scale = r.scalars[0], r.scalars[1]
    low, high, m_low, m_high = (r.limits[j] for j in range(4))
    phase = (pk.masks[1] + pk.masks[2]) * k.dt

    def sample(t, n):
        n, a = fused.draw(t, n, r.u[i, t, rows], r.mean[t], r.std[t], gamma, scale, low, high)
        r.samples[t, rows] = a
        return n, a

    def rewarded(t, carry):
        frames, n, ret = carry
        n, a = sample(t, n)
        a = jnp.clip(a, m_low, m_high)
        new = fused.step(pk, frames, a, a * phase, k.activation, matmul(k.dtype), k.chunk)
        return frames[1:] + (new,), n, ret + _reward(r, new, r.v_des[t], yaw_scale)

    start = tuple(jnp.zeros((k.block, WIDTH), jnp.float32) + r.frames[f] for f in range(r.frames.shape[0]))
    zero = jnp.zeros((k.block, WIDTH), jnp.float32)
    _, n, ret = jax.lax.fori_loop(0, r.knobs[0], rewarded, (start, zero, jnp.zeros((k.block,), jnp.float32)))
    jax.lax.fori_loop(r.knobs[0], r.mean.shape[0], lambda t, n: sample(t, n)[0], n)
    index = b * k.block + jnp.arange(k.block)
    r.returns[rows] = jnp.where(index < k.population, ret, -jnp.inf)


def _rank(r: _Refs, k: Kernel, row):
    """The rank of tile `row`'s samples: how many samples come before each in lax.top_k's order
    (a larger return, or an equal one and a lower index)."""
    rows = pl.ds(row * k.tile, k.tile)
    mine, me = r.returns[rows][:, None], (row * k.tile + jnp.arange(k.tile))[:, None]

    def against(col, count):
        cols = pl.ds(col * k.tile, k.tile)
        theirs, them = r.returns[cols][None, :], (col * k.tile + jnp.arange(k.tile))[None, :]
        before = (theirs > mine) | ((theirs == mine) & (them < me))
        return count + jnp.sum(before.astype(jnp.int32), axis=1)

    r.rank[rows] = jax.lax.fori_loop(0, k.tiles, against, jnp.zeros((k.tile,), jnp.int32))


def _elite_sums(r: _Refs, k: Kernel, values, zero):
    """(the sum over the elites, the top sample's) of values(rows): (tile,) returns or (tile,
    WIDTH) samples, each from `zero`: () or (1, WIDTH)."""
    def add(j, acc):
        rows = pl.ds(j * k.tile, k.tile)
        rank, v = r.rank[rows], values(rows)
        rank = rank if v.ndim == 1 else rank[:, None]
        pick = lambda chosen: jnp.sum(jnp.where(chosen, v, 0.0), axis=0, keepdims=v.ndim > 1)
        return acc[0] + pick(rank < k.elites), acc[1] + pick(rank == 0)

    return jax.lax.fori_loop(0, k.tiles, add, (zero, zero))


def _update(r: _Refs, k: Kernel, better):
    """The elites' mean and std (floored, as cem.CEM.plan: std of the elites) of every step, and
    the best sample where this iteration's top beats the best so far."""
    floor, zero = r.limits[4], jnp.zeros((1, WIDTH), jnp.float32)

    def at(t, _):
        total, top = _elite_sums(r, k, lambda rows: r.samples[t, rows], zero)
        mean = total / k.elites
        var = _elite_sums(r, k, lambda rows: (r.samples[t, rows] - mean) ** 2, zero)[0] / k.elites
        r.mean[t] = mean
        r.std[t] = jnp.maximum(jnp.sqrt(var), floor)
        r.best[t] = jnp.where(better, top, r.best[t])

    jax.lax.fori_loop(0, r.mean.shape[0], at, None)


def _plan_kernel(*refs, k: Kernel, yaw_scale: float):
    r = _Refs(*refs)
    sync = (lambda: None) if k.interpret else _barrier()

    def start(t, _):
        r.mean[t], r.std[t], r.best[t] = r.mu0[t], r.sigma0[t], r.mu0[t]

    jax.lax.fori_loop(0, r.mean.shape[0], start, None)
    for j in range(k.slots // k.tile):  # samples past the population return -inf: never elected
        r.returns[pl.ds(j * k.tile, k.tile)] = jnp.full((k.tile,), -jnp.inf, jnp.float32)
    sync()

    def iteration(i, best_return):
        jax.lax.fori_loop(0, r.u.shape[2] // k.block, lambda b, _: _draw_block(r, k, i, b, yaw_scale), None)
        sync()
        jax.lax.fori_loop(0, k.tiles, lambda row, _: _rank(r, k, row), None)
        sync()
        total, top = _elite_sums(r, k, lambda rows: r.returns[rows], jnp.zeros((), jnp.float32))
        r.elite_returns[i] = total / k.elites
        better = top > best_return
        _update(r, k, better)
        sync()
        return jnp.where(better, top, best_return)

    r.top[0] = jax.lax.fori_loop(0, r.knobs[1], iteration, jnp.float32(-jnp.inf))


def _barrier():
    from jax.experimental.pallas import triton as plt

    return plt.debug_barrier


class Inputs(NamedTuple):
    """One plan's inputs in the kernel's layouts (see `_Refs` for each)."""

    scalars: jax.Array
    knobs: jax.Array
    frames: jax.Array
    mu0: jax.Array
    sigma0: jax.Array
    u: jax.Array
    v_des: jax.Array
    limits: jax.Array
    reward: jax.Array


def plan_pallas(pk: Packed, x: Inputs, k: Kernel, yaw_scale: float):
    """The whole plan in one kernel -> (mean, std, best (H, WIDTH) in the action layout, best
    return (), elite returns (I,))."""
    horizon, iters = x.mu0.shape[0], x.u.shape[0]
    weights = (pk.frame_w, pk.yaw_w, pk.act_w, pk.b1, pk.w2, pk.b2, pk.masks)
    ins = tuple(x) + weights
    f32 = lambda *s, dt=jnp.float32: jax.ShapeDtypeStruct(s, dt)
    outs = (f32(horizon, 1, WIDTH), f32(horizon, 1, WIDTH), f32(horizon, 1, WIDTH), f32(1), f32(iters),
            f32(horizon, k.slots, WIDTH), f32(k.slots), f32(k.slots, dt=jnp.int32))
    full = lambda s: pl.BlockSpec(s.shape, lambda n=len(s.shape): (0,) * n)
    kw = {} if k.interpret else {"compiler_params": fused._triton_params(k.num_warps)}
    mean, std, best, top, elite_returns, *_ = pl.pallas_call(
        functools.partial(_plan_kernel, k=k, yaw_scale=yaw_scale), out_shape=outs,
        in_specs=[full(a) for a in ins], out_specs=tuple(full(o) for o in outs), interpret=k.interpret, **kw,
    )(*ins)
    return mean[:, 0], std[:, 0], best[:, 0], top[0], elite_returns


def _lane(*lanes):
    return jnp.zeros((WIDTH,), jnp.float32).at[jnp.asarray(lanes)].set(1.0)


def model_planner(model, mp, task: TaskConfig, **settings):
    """The whole-plan hook of `cem.CEM(..., whole_plan=...)`: (planner, PlannerState, ModelState,
    u (I, H, P, A) every iteration's raw draw, knobs) -> (mean, std, best, best return, elite
    returns), as `CEM.plan`'s loop computes them, for task `task`.
    `settings`: `Kernel`'s dtype, block, tile, resident, chunk, interpret, num_warps. Ensembles of
    one hidden layer as in `fused.model_rollout`."""
    tasks.check_tracking(task.name, "the fused plan")
    model, mp = model.merged(mp)
    why = carried_unsupported(model)
    if why:
        raise ValueError(f"the fused plan cannot run this model: {why}")
    spec = model.spec
    settings = {"dtype": jnp.float32, "interpret": jax.default_backend() != "gpu", **settings}
    pk = fused.pack(model, mp, settings["dtype"], act_width=WIDTH)
    model_limits = jnp.stack([jnp.asarray(spec.action_low), jnp.asarray(spec.action_high)])
    lanes = jnp.stack([_lane(O.VEL.start), _lane(O.YAW), _lane(O.RPY.start, O.RPY.start + 1)])[:, None]
    yaw_scale = 180.0 / math.pi if task.yaw_unit == "deg" else 1.0

    def whole_plan(planner, ps, state, u, knobs):
        iters, horizon, population = u.shape[:3]
        k = Kernel(_ACT[model.activation], population=population, elites=planner.config.elites, dt=spec.control_dt,
                   **settings)
        k = dataclasses.replace(k, block=max(16, min(fused._pow2(k.block), fused._pow2(population))),
                                tile=max(16, min(k.tile, fused._pow2(population))))
        rolled = -(-population // k.block) * k.block
        t = (state.t + 1 + jnp.arange(horizon)) * spec.control_dt  # the time of each predicted observation
        knobs = knobs.replace(horizon=jnp.clip(knobs.horizon, 0, horizon), iterations=jnp.clip(knobs.iterations, 0, iters))
        limits = jnp.concatenate([jnp.stack([planner.low, planner.high]), model_limits, planner.floor[None]])
        x = Inputs(jnp.stack([knobs.gamma, jnp.sqrt(1.0 - knobs.gamma**2)]).astype(jnp.float32),
                   jnp.stack([knobs.horizon, knobs.iterations]).astype(jnp.int32),
                   fused.frame_tiles(state.history[-spec.history:])[:, None],
                   fused.action_lanes(ps.mean)[:, None], fused.action_lanes(ps.std)[:, None],
                   jnp.pad(fused.action_lanes(u), ((0, 0), (0, 0), (0, rolled - population), (0, 0))),
                   tasks.desired_speed(t, task).astype(jnp.float32),
                   fused.action_lanes(limits.astype(jnp.float32))[:, None], lanes)
        mu, sigma, best, top, elite_returns = plan_pallas(pk, x, k, yaw_scale)
        a, ran = spec.act_dim, jnp.arange(iters) < knobs.iterations
        return mu[:, :a], sigma[:, :a], best[:, :a], top, jnp.where(ran, elite_returns, jnp.nan)

    return whole_plan
