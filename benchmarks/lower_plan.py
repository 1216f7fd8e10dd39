"""Does the whole-plan kernel (cem.rollout=fused_plan, plan/fused_plan.py) lower for the GPU?
Checked from any machine, a CPU-only one included: each case is traced and lowered for CUDA
(`jax.jit(fn).trace(*args).lower(lowering_platforms=("cuda",))`) with the kernel compiled (not
interpreted, Triton compiler params), which runs Pallas' Triton lowering (an op or a shape Triton
cannot take raises there), and the lowered module must hold exactly one Triton call: the whole
plan. Nothing runs; no GPU needed.

Cases: one CEM plan at the preset's sizes (paper: 5 iterations of 400 samples x 75 steps, MLP 256
tanh), alone and --vmap plans vmapped (each its own model and key, as the runner plans its
seeds), float32 and bfloat16 products, for each --block.

On a GPU, --check also runs each float32 case compiled and compares its plan with the XLA plan's
(`CEM.plan` with `Dynamics.step` scanned, the same key), both with IEEE float32 products
(jax.default_matmul_precision("highest"); by default both use TF32), so that they elect the same
elites: the largest difference of each result (mean, std, best, best return, elite returns).

    python benchmarks/lower_plan.py [--preset paper] [--vmap 192] [--dtypes float32,bfloat16] [--blocks 16] [--check]

Prints one JSON line per case (the Triton calls found, the lowering's seconds, with --check the
differences) and exits 1 if any case fails to lower or does not hold its one kernel.
"""

import argparse
import json
import sys

import jax
import jax.numpy as jnp

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import preset
from mjx_mbrl.model import network
from mjx_mbrl.plan import cem, controllers, fused_plan
from mjx_mbrl.sim import tg

from lower_kernels import lowered  # beside this file (the scripts run as `python benchmarks/...`)


def plan_case(cfg, plans: int, dtype: str, block: int, kernel: bool = True):
    """(fn, args): `plans` CEM plans through the whole-plan kernel (compiled for Triton; or through
    the XLA rollout: kernel False), vmapped over models and keys when plans > 1."""
    model = network.build(cfg)
    low, high = tg.action_bounds(cfg.robot)
    start = controllers.ModelState(jnp.zeros((cfg.state_frames, O.DIM)), jnp.zeros((), jnp.int32))
    mean = jnp.tile(tg.nominal_action(cfg.tg), (cfg.cem.horizon, 1))
    knobs = cem.knobs(cfg.cem)

    def one(mp, key):
        f = model.spec.history
        step = lambda s, a: controllers.ModelState(jnp.concatenate([s.history[1:], model.step(mp, s.history[-f:], a)[-1:]]),
                                                   s.t + 1)
        whole = fused_plan.model_planner(model, mp, cfg.task, dtype=jnp.dtype(dtype),
                                         block=block, interpret=False) if kernel else None
        planner = cem.CEM(cfg.cem, step, controllers.task_reward(cfg), low, high, whole_plan=whole)
        return planner.plan(planner.init(mean, key), start, knobs)[1]

    keys = jax.random.split(jax.random.PRNGKey(0), max(plans, 1))
    params = jax.vmap(model.init)(keys)
    if plans == 1:
        return one, (jax.tree.map(lambda x: x[0], params), keys[0])
    return jax.vmap(one), (params, keys)


def check(cfg, plans: int, block: int) -> dict:
    """The largest difference of each result between the kernel's plans and the XLA plans; with
    plans > 1 also how many plans differ (mean off by > 1e-3) and the XLA best returns of the
    first 8 of them, the first iteration's largest elite-return difference (the same draws, before
    any elite set can differ), and the vmapped kernel against the kernel run alone on plan 0 and
    the first 3 differing plans."""
    with jax.default_matmul_precision("highest"):
        fn, args = plan_case(cfg, plans, "float32", block)
        ref_fn, _ = plan_case(cfg, plans, "float32", block, kernel=False)
        got, want = jax.jit(fn)(*args), jax.jit(ref_fn)(*args)
        diff = lambda x, y: float(jnp.nanmax(jnp.abs(x - y)))
        row = {f"max_diff_{f}": diff(getattr(got, f), getattr(want, f))
               for f in ("mean", "std", "best", "best_return", "elite_returns")}
        if plans > 1:
            per_plan = jnp.abs(got.mean - want.mean).reshape(plans, -1).max(1)
            differing = jnp.flatnonzero(per_plan > 1e-3).tolist()
            row["plans_differing"] = len(differing)
            row["differing_best_returns"] = [round(float(want.best_return[j]), 2) for j in differing[:8]]
            row["largest_best_return"] = float(jnp.abs(want.best_return).max())
            row["max_diff_first_elite_return"] = diff(got.elite_returns[:, 0], want.elite_returns[:, 0])
            alone, _ = plan_case(cfg, 1, "float32", block)
            alone = jax.jit(alone)
            row["max_diff_vmapped_vs_alone"] = max(
                diff(got.mean[j], alone(*jax.tree.map(lambda x: x[j], args)).mean) for j in [0] + differing[:3])
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--vmap", type=int, default=192)
    p.add_argument("--dtypes", default="float32,bfloat16")
    p.add_argument("--blocks", default="16")
    p.add_argument("--check", action="store_true", help="on a GPU: run the float32 cases, compare with the XLA plan")
    a = p.parse_args()
    if a.check and jax.default_backend() != "gpu":
        p.error("--check runs the compiled kernel: it needs a GPU")
    cfg = preset(a.preset).override(["cem.rollout=fused_plan"]).validate()
    c = cfg.cem
    failed = False
    for dtype in a.dtypes.split(","):
        for block in (int(b) for b in a.blocks.split(",")):
            for plans in (1, a.vmap):
                row = {"case": "fused_plan", "preset": a.preset, "plans": plans, "dtype": dtype, "block": block,
                       "iterations": c.iterations, "population": c.population, "horizon": c.horizon,
                       "hidden": list(cfg.model.hidden)}
                row.update(lowered(*plan_case(cfg, plans, dtype, block), expected=1))
                if a.check and row["ok"] and dtype == "float32":
                    row.update(check(cfg, plans, block))
                failed |= not row["ok"]
                print(json.dumps(row), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
