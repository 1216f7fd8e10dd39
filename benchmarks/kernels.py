"""The fused planner's kernels alone, one CEM iteration's rollout at the preset's
sizes (paper: 400 samples x 75 steps, MLP 256 tanh), side by side in one process, each checked
against the XLA reference first (`Dynamics.step` scanned per sample, on the same samples):

- v1: `fused.rollout_pallas`, last round's kernel (the samples drawn and tiled outside it; the
  first layer's frame weights loaded every step), 16 samples a program;
- v2: `fused.sample_rollout_pallas`, the sampling inside the kernel (the noise's recurrence from
  the raw draw, the clip), at 16-128 samples a program, the weights resident (loaded once a
  program), loaded every step, or loaded a hidden slice at a time (chunkN); 4 or 8 warps;
  float32 or bfloat16 products (--variants).

Median wall time of one call over --repeats, alone and --vmap calls vmapped (seeds x episodes),
and the time per rollout step (/ horizon). On a CPU the kernels run interpreted (slow; checks only).

    python benchmarks/kernels.py [--preset paper] [--variants ...] [--vmap 192] [--repeats 20]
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
from mjx_mbrl.model import network
from mjx_mbrl.model import fused
from mjx_mbrl.plan import cem
from mjx_mbrl.sim import tg


# kernel:dtype:block:mode:warps, mode (v2) resident | per_step | chunkN; in order of interest (a
# run's time limit may cut the list)
VARIANTS = ",".join([
    "v1:float32:16:per_step:4", "v2:float32:16:resident:4", "v2:float32:16:per_step:4", "v2:float32:64:chunk64:4",
    "v2:float32:128:chunk64:8", "v2:float32:32:resident:4", "v2:float32:64:resident:4", "v2:float32:16:chunk64:4",
    "v2:float32:64:chunk64:8", "v2:float32:128:chunk32:8", "v1:bfloat16:16:per_step:4", "v2:bfloat16:16:resident:4",
    "v2:bfloat16:64:chunk64:4", "v2:bfloat16:128:chunk64:8"])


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
    p.add_argument("--variants", default=VARIANTS, help="comma-separated kernel:dtype:block:mode:warps")
    p.add_argument("--vmap", type=int, default=192)
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args()
    cfg = preset(a.preset).validate()
    c = cfg.cem
    model = network.build(cfg)
    mp = model.init(jax.random.PRNGKey(0))
    act = network._ACT[model.activation]
    spec = model.spec
    low, high = tg.action_bounds(cfg.robot)
    h, pop = c.horizon, c.population
    hist = jnp.zeros((spec.history, O.DIM)).at[:, O.PHASES].set(jnp.array([0.0, np.pi, np.pi, 0.0]))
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

    def report(name, fn, x):
        try:
            measure(name, fn, x)
        except Exception as e:  # a variant that does not lower: say so, go on with the next
            print(json.dumps({"variant": name, "device": device, "error": f"{type(e).__name__}: {str(e)[:300]}"}),
                  flush=True)

    def measure(name, fn, x):
        """fn(x) -> frames (H, P, WIDTH); x: its per-call input, stacked --vmap times for the batch."""
        d = jnp.swapaxes(fn(x), 0, 1)[..., : O.PHASES.start] - ref[..., : O.PHASES.start]
        err = float(jnp.max(jnp.abs(d.at[..., O.YAW].set(O.wrap(d[..., O.YAW])))))
        t1 = timed(fn, (x,), a.repeats)
        xs = jax.tree.map(lambda v: jnp.broadcast_to(v, (a.vmap,) + v.shape) + 0.0, x)
        tv = timed(jax.vmap(fn), (xs,), a.repeats) if a.vmap > 1 else float("nan")
        row = {"variant": name, "device": device,
               "population": pop, "horizon": h, "hidden": list(cfg.model.hidden), "max_err_vs_xla": err,
               "one_ms": round(1e3 * t1, 3), "us_per_step": round(1e6 * t1 / h, 2),
               f"vmap{a.vmap}_ms": round(1e3 * tv, 3), "date": time.strftime("%Y-%m-%d")}
        print(json.dumps(row), flush=True)

    packs = {}
    for item in a.variants.split(","):
        kind, dname, block, mode, warps = item.split(":")
        dtype, block, warps = jnp.dtype(dname), int(block), int(warps)
        if kind == "v1":
            pk1 = packs.setdefault(("v1", dname), fused.pack(model, mp, dtype))
            tiles = fused.action_tiles(spec, jnp.swapaxes(samples, 0, 1))
            report(item, lambda t, pk1=pk1, dtype=dtype, block=block, warps=warps: fused.rollout_pallas(
                pk1, frames0, *t, act, dtype=dtype, block=block, num_warps=warps), tiles)
            continue
        pk2 = packs.setdefault(("v2", dname), fused.pack(model, mp, dtype, act_width=fused.WIDTH))
        chunk = int(mode[5:]) if mode.startswith("chunk") else None
        mul, sl = fused.action_lanes(mu), fused.action_lanes(sigma)

        def v2(ul, pk2=pk2, dtype=dtype, block=block, warps=warps, mode=mode, chunk=chunk):
            return fused.sample_rollout_pallas(pk2, frames0, mul, sl, ul, gamma, limits, spec.control_dt, act, dtype,
                                               block, num_warps=warps, resident=mode == "resident", chunk=chunk)[1]
        report(item, v2, fused.action_lanes(u))


if __name__ == "__main__":
    main()
