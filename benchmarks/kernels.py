"""The fused planner's kernels alone (issue 29 item 1), one CEM iteration's rollout at the preset's
sizes (paper: 400 samples x 75 steps, MLP 256 tanh), side by side in one process, each checked
against the XLA reference first (`Dynamics.step` scanned per sample, on the same samples):

- v1: `fused.rollout_pallas`, last round's kernel (the samples drawn and tiled outside it; the
  first layer's frame weights loaded every step), 16 samples a program;
- v2: `fused.sample_rollout_pallas`, the sampling inside the kernel (the noise's recurrence from
  the raw draw, the clip), at --blocks samples a program, the weights resident (loaded once a
  program) or loaded every step, float32 or bfloat16 products.

Median wall time of one call over --repeats, alone and --vmap calls vmapped (seeds x episodes),
and the time per rollout step (/ horizon). On a CPU the kernels run interpreted (slow; checks only).

    python benchmarks/kernels.py [--preset paper] [--blocks 16,32,64,128] [--vmap 192] [--repeats 20]
"""

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import preset
from mjx_mbrl.model import dynamics as D
from mjx_mbrl.model import fused
from mjx_mbrl.plan import cem, controllers
from mjx_mbrl.sim import tg


def timed(fn, args, repeats):
    f = jax.jit(fn)
    jax.block_until_ready(f(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--blocks", default="16,32,64,128")
    p.add_argument("--vmap", type=int, default=192)
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args()
    cfg = preset(a.preset).validate()
    c = cfg.cem
    model = D.build(cfg)
    mp = model.init(jax.random.PRNGKey(0))
    act = D._ACT[model.activation]
    spec = model.spec
    low, high = tg.action_bounds(cfg.robot)
    h, pop = c.horizon, c.population
    hist = jnp.zeros((spec.history, O.DIM)).at[:, O.PHASES].set(jnp.array([0.0, np.pi, np.pi, 0.0]))
    state = controllers.ModelState(hist, jnp.zeros((), jnp.int32))
    mu = jnp.tile(tg.nominal_action(cfg.tg), (h, 1))
    sigma = jnp.broadcast_to(c.init_std * 0.5 * (high - low), mu.shape)
    u = cem.raw_draw(jax.random.PRNGKey(1), (pop, h, 12))  # (H, P, A)
    gamma = jnp.float32(c.gamma)
    samples = jnp.clip(mu + sigma * cem.correlated_noise(jax.random.PRNGKey(1), (pop, h, 12), gamma),
                       low, high)  # (P, H, A): what v2 draws inside from u
    ref = jax.jit(jax.vmap(lambda s: jax.lax.scan(
        lambda hh, x: (model.step(mp, hh, x),) * 2, hist, s)[1][:, -1]))(samples)  # (P, H, 18)
    device = jax.devices()[0].device_kind
    m_low, m_high = jnp.asarray(spec.action_low), jnp.asarray(spec.action_high)
    limits = fused.action_lanes(jnp.stack([low, high, m_low, m_high]).astype(jnp.float32))
    frames0 = fused.frame_tiles(hist)

    def report(name, fn, x, block, dtype, resident=None):
        """fn(x) -> frames (H, P, WIDTH); x: its per-call input, stacked --vmap times for the batch."""
        d = jnp.swapaxes(fn(x), 0, 1)[..., : O.PHASES.start] - ref[..., : O.PHASES.start]
        err = float(jnp.max(jnp.abs(d.at[..., O.YAW].set(fused._wrap(d[..., O.YAW])))))
        t1 = timed(fn, (x,), a.repeats)
        xs = jax.tree.map(lambda v: jnp.broadcast_to(v, (a.vmap,) + v.shape) + 0.0, x)
        tv = timed(jax.vmap(fn), (xs,), a.repeats) if a.vmap > 1 else float("nan")
        row = {"kernel": name, "device": device, "block": block, "dtype": dtype, "resident": resident,
               "population": pop, "horizon": h, "hidden": list(cfg.model.hidden), "max_err_vs_xla": err,
               "one_ms": round(1e3 * t1, 3), "us_per_step": round(1e6 * t1 / h, 2),
               f"vmap{a.vmap}_ms": round(1e3 * tv, 3), "date": time.strftime("%Y-%m-%d")}
        print(json.dumps(row), flush=True)

    for dtype in (jnp.float32, jnp.bfloat16):
        dname = jnp.dtype(dtype).name
        pk1 = fused.pack(model, mp, dtype)
        tiles = fused.action_tiles(spec, jnp.swapaxes(samples, 0, 1))
        report("v1", lambda t: fused.rollout_pallas(pk1, frames0, *t, act, dtype=dtype, block=16), tiles, 16, dname)
        pk2 = fused.pack(model, mp, dtype, act_width=fused.WIDTH)
        mul, sl = fused.action_lanes(mu), fused.action_lanes(sigma)
        for block in [int(b) for b in a.blocks.split(",")]:
            for resident in (True, False):
                def v2(ul, block=block, resident=resident):
                    return fused.sample_rollout_pallas(pk2, frames0, mul, sl, ul, gamma, limits, spec.control_dt, act,
                                                       dtype, block, resident=resident)[1]
                report("v2", v2, fused.action_lanes(u), block, dname, resident)


if __name__ == "__main__":
    main()
