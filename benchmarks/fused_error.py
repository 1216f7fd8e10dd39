"""Open-loop error of the fused rollout's bfloat16 products.

`python benchmarks/fused_error.py CHECKPOINT [STEPS]`: for every training seed of a `train`
checkpoint, the model predicts STEPS (default 75, one plan's horizon) steps open loop from each of
the last collected episode's starts t0 = 200, 400, ... (shorter episodes: one start), with the recorded actions, three ways: the
reference (`Dynamics.step`, float32), the fused rollout with float32 products and with bfloat16
products (the Pallas kernel on a GPU, the packed XLA scan elsewhere). Prints one JSON line: the
forward-velocity error of each path against the recorded truth (mean abs, m/s) and each fused
path's deviation from the reference (mean and max abs, m/s)."""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.model import fused, network
from mjx_mbrl.run import runner
from mjx_mbrl.plan.controllers import ModelState


def main(path: str, steps: int = 75) -> dict:
    _, rs, meta = runner.load_run(path)
    cfg = runner.trained_config(path)
    model = network.build(cfg)
    kernel = "pallas" if jax.default_backend() == "gpu" else "scan"
    hist = model.spec.history
    errs = {k: [] for k in ("reference", "float32", "bfloat16")}
    dev = {k: [] for k in ("float32", "bfloat16")}
    for s in range(meta.runs):
        mp = jax.tree.map(lambda x: x[s], rs.train.best)
        buf = jax.tree.map(lambda x: x[s], rs.buffer)
        last = (int(buf.count) - 1) % buf.capacity
        obs, acts, length = np.asarray(buf.obs[last]), np.asarray(buf.actions[last]), int(buf.length[last])
        starts = range(max(hist - 1, min(200, length - steps - 1)), length - steps, 200)
        rolls = {name: fused.model_rollout(model, mp, kernel, dt) for name, dt in
                 (("float32", jnp.float32), ("bfloat16", jnp.bfloat16))}  # the model packed once per seed
        for t0 in starts:
            h0 = jnp.asarray(obs[t0 - hist + 1: t0 + 1])
            a = jnp.asarray(acts[t0: t0 + steps])
            true = obs[t0 + 1: t0 + 1 + steps, 0]
            ref = np.asarray(network.open_loop(model, mp, h0, a))[:, 0]
            errs["reference"].append(np.mean(np.abs(ref - true)))
            for name, roll in rolls.items():
                pred = roll(ModelState(h0, jnp.zeros((), jnp.int32)), a[None])
                v = np.asarray(pred.history[0, :, -1, 0])
                errs[name].append(np.mean(np.abs(v - true)))
                dev[name].append(np.abs(v - ref))
    out = {"bench": "fused_error", "device": str(jax.devices()[0].device_kind), "kernel": kernel,
           "seeds": meta.runs, "windows": len(errs["reference"]), "steps": steps,
           "mae_vs_truth": {k: round(float(np.mean(v)), 4) for k, v in errs.items()},
           "dev_from_reference_mean": {k: float(f"{np.mean(v):.3g}") for k, v in dev.items()},
           "dev_from_reference_max": {k: float(f"{np.max(v):.3g}") for k, v in dev.items()}}
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main(sys.argv[1], *(int(x) for x in sys.argv[2:3]))
