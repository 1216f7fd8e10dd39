"""Forms of the multi-step loss's recursion, one Adam update's loss and gradient
for `--seeds` models vmapped, side by side in one process at the preset's sizes (paper: n = 20,
256 windows, MLP 256 tanh), on random windows:

- step: `losses.multi_step_loss` as training runs it (each recursion step computes its true
  target and its squared error inside the loop);
- light: a candidate, the same sums with the targets computed for all n steps before the loop and
  the errors after it, so the loop carries the model's steps alone (fewer kernels a step on a GPU,
  where a 64-model round is 4,000 dependent steps of ~20 kernels each: docs/BENCHMARKS.md);
- carried: `model.loss_rollout=carried` (carried.carried);
- fused: `model.loss_rollout=fused` (fused_loss.py: the recursion as a forward and a backward Pallas
  kernel; on a CPU interpreted, slowly).

Each form's loss is compared with step's first (printed as max_abs_diff). Median wall time over
--repeats after a warm-up.

    python benchmarks/loss_forms.py [--preset paper] [--seeds 64] [--repeats 20]
"""

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import preset
from mjx_mbrl.model import losses, network


def light_loss(model, mp, hist0, actions, obs, steps):
    def one(h0, acts, ob):
        target = jax.vmap(lambda a, b: model.target_normalized(mp, a, b))(ob[:-1], ob[1:])

        def body(h, a):
            pred = model.delta_normalized(mp, h, a)
            return model.advance(h, a, mp.norm.y_mean + mp.norm.y_std * pred), pred

        return jnp.sum((target - jax.lax.scan(body, h0, acts)[1]) ** 2, -1)

    errs = jax.vmap(one)(hist0, actions, obs)
    return jnp.mean(jnp.sum(jnp.where(jnp.arange(errs.shape[1]) < steps, errs, 0.0), 1) / steps)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--seeds", type=int, default=64)
    p.add_argument("--repeats", type=int, default=20)
    args = p.parse_args()
    cfg = preset(args.preset)
    model = network.build(cfg)
    S, B, n, H = args.seeds, cfg.model.batch_size, cfg.model.multi_step, cfg.robot.history
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    nets = jax.vmap(lambda k: model.init(k).net)(jax.random.split(keys[0], S))
    norm = model.init(keys[0]).norm
    hist0 = jax.random.normal(keys[1], (S, B, H, O.DIM))
    acts = jax.random.normal(keys[2], (S, B, n, 12))
    obs = jax.random.normal(keys[3], (S, B, n + 1, O.DIM))
    forms = {
        "step": lambda mp, h, a, o: losses.multi_step_loss(model, mp, h, a, o, steps=n),
        "light": lambda mp, h, a, o: light_loss(model, mp, h, a, o, n),
        "carried": lambda mp, h, a, o: losses.multi_step_loss(model, mp, h, a, o, steps=n, rollout="carried"),
        "fused": lambda mp, h, a, o: losses.multi_step_loss(model, mp, h, a, o, steps=n, rollout="fused"),
    }
    fns, ref = {}, None
    for name, loss in forms.items():
        f = jax.jit(jax.vmap(jax.value_and_grad(lambda net, h, a, o, loss=loss: loss(network.ModelParams(net, norm), h, a, o))))
        t0 = time.perf_counter()
        value = jax.block_until_ready(f(nets, hist0, acts, obs))[0]
        ref = value if ref is None else ref
        fns[name] = (f, time.perf_counter() - t0, float(jnp.max(jnp.abs(value - ref))))
    times = {name: [] for name in fns}
    for _ in range(args.repeats):  # interleaved
        for name, (f, _, _) in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(nets, hist0, acts, obs))
            times[name].append(time.perf_counter() - t0)
    for name, (_, first_s, diff) in fns.items():
        print(json.dumps({"bench": "loss_forms", "device": str(jax.devices()[0].device_kind), "preset": args.preset,
                          "seeds": S, "batch": B, "multi_step": n, "form": name, "first_call_s": round(first_s, 2),
                          "median_ms": round(1e3 * statistics.median(times[name]), 3), "max_abs_diff": diff}))


if __name__ == "__main__":
    main()
