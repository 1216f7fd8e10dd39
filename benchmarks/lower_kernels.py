"""Do the Pallas kernels lower for the GPU? Checked from any machine, a CPU-only one included:
each case is traced and lowered for CUDA (`jax.jit(fn).trace(*args).lower(lowering_platforms=
("cuda",))`), which runs Pallas' Triton lowering (an op Triton cannot take raises there), and the
lowered module is searched for the Triton calls it should hold. Nothing runs; no GPU needed.

Cases: the value and gradient of the multi-step loss with model.loss_rollout=fused
(fused_loss.py: one forward, one backward kernel) at the preset's sizes (paper: MLP 256 tanh,
256 windows, n = 20), vmapped over --models models, float32 and bfloat16 products.

    python benchmarks/lower_kernels.py [--preset paper] [--models 4] [--dtypes float32,bfloat16]

Prints one JSON line per case (the Triton calls found, the lowering's seconds) and exits 1 if any
case fails to lower or lacks its kernels.
"""

import argparse
import dataclasses
import json
import sys
import time
import traceback

import jax

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import preset
from mjx_mbrl.model import losses, network

TRITON_CALL = "__gpu$xla.gpu.triton"


def loss_case(cfg, models: int, dtype: str, rollout: str = "fused"):
    """(fn, args, kernels expected): vmapped value_and_grad of the multi-step loss (model.loss_rollout
    `rollout`) on random windows."""
    model = dataclasses.replace(network.build(cfg), dtype=dtype)
    b, n, f = cfg.model.batch_size, cfg.model.multi_step, cfg.robot.history
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    nets = jax.vmap(lambda k: model.init(k).net)(jax.random.split(keys[0], models))
    norm = model.init(keys[0]).norm
    data = (jax.random.normal(keys[1], (models, b, f, O.DIM)), jax.random.normal(keys[2], (models, b, n, 12)),
            jax.random.normal(keys[3], (models, b, n + 1, O.DIM)))

    def fn(net, hist0, actions, obs):
        return jax.value_and_grad(lambda w: losses.multi_step_loss(
            model, network.ModelParams(w, norm), hist0, actions, obs, steps=n, rollout=rollout))(net)

    return jax.vmap(fn), (nets,) + data, 2 if rollout == "fused" else 0


def lowered(fn, args, expected: int) -> dict:
    """Lower `fn(*args)` for CUDA: {ok, triton_calls, lower_s} (ok: `expected` Triton calls found),
    or {ok: False, error, lower_s} where the lowering raises (its traceback on stderr)."""
    t0 = time.perf_counter()
    try:
        text = jax.jit(fn).trace(*args).lower(lowering_platforms=("cuda",)).as_text()
    except Exception as e:  # noqa: BLE001 - the failure is the report
        traceback.print_exc()
        row = {"ok": False, "error": f"{type(e).__name__}: {str(e)[:500]}"}
    else:
        found = text.count(TRITON_CALL)
        row = {"ok": found == expected, "triton_calls": found, "expected": expected}
    return {**row, "lower_s": round(time.perf_counter() - t0, 2)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--models", type=int, default=4)
    p.add_argument("--dtypes", default="float32,bfloat16")
    a = p.parse_args(argv)
    cfg = preset(a.preset).validate()
    failed = False
    for dtype in a.dtypes.split(","):
        row = {"case": "fused_loss value_and_grad", "preset": a.preset, "models": a.models, "dtype": dtype,
               "hidden": list(cfg.model.hidden), "batch": cfg.model.batch_size, "multi_step": cfg.model.multi_step}
        row.update(lowered(*loss_case(cfg, a.models, dtype)))
        failed |= not row["ok"]
        print(json.dumps(row), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
