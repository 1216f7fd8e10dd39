"""Where one CEM plan's time goes, each part beside the plan's MLP chain in one
process, the parts timed in turn within each repeat (so that a machine whose speed drifts, as this
project's 2-core CPUs do, slows every part alike): the whole plan on the XLA path and on the
fused path (off a GPU: the carried rollout), each at scan unroll 1 and 5; the chain alone
(iterations x horizon dependent steps of the model's network on a (population, inputs) batch, as
`bench plan` times it); the sampling noise; the iterations' rollouts alone, XLA and carried.
Median over the repeats, and the ratio to the chain.

    python benchmarks/plan_parts.py [--preset paper] [--repeats 20]
"""

import argparse
import statistics
import time

import jax
import jax.numpy as jnp

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import preset
from mjx_mbrl.core.rollout import rollout
from mjx_mbrl.model import network
from mjx_mbrl.model import carried
from mjx_mbrl.plan import cem, controllers
from mjx_mbrl.sim import tg


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args()
    cfg = preset(a.preset).validate()
    c = cfg.cem
    model = network.build(cfg)
    mp = model.init(jax.random.PRNGKey(0))
    low, high = tg.action_bounds(cfg.robot)
    start = controllers.ModelState(jnp.zeros((cfg.robot.history, O.DIM)), jnp.zeros((), jnp.int32))
    mean = jnp.tile(tg.nominal_action(cfg.tg), (c.horizon, 1))
    knobs = cem.knobs(c)
    samples = jnp.clip(mean + 0.1 * jax.random.normal(jax.random.PRNGKey(2), (c.population,) + mean.shape), low, high)

    def plan(overrides):
        planner = controllers.model_controller(cfg.override(overrides).validate(), model, mp, low, high).planner
        return lambda k: planner.plan(planner.init(mean, k), start, knobs)[1].mean

    def chain(k):
        x = jax.random.normal(k, (c.population, model.in_dim))
        body = lambda x, _: (x.at[:, : model.spec.delta_dim].add(1e-3 * model.apply_net(mp.net, x)), None)
        return jax.lax.scan(body, x, None, length=c.iterations * c.horizon)[0]

    def noise(k):
        keys = jax.random.split(k, c.iterations)
        return jax.vmap(lambda kk: cem.correlated_noise(kk, (c.population,) + mean.shape, knobs.gamma))(keys)

    step = controllers.model_controller(cfg, model, mp, low, high).planner.step
    fd = carried.fold(model.merged(mp)[1])  # an ensemble: its members as one network, as the planner runs it

    def iterations(roll):  # the plan's rollouts alone: one per iteration, each feeding the next
        def body(s, _):
            return s + 1e-6 * roll(s).sum(), None
        return lambda k: jax.lax.scan(body, samples, None, length=c.iterations)[0]

    xla_roll = jax.vmap(lambda acts: rollout(step, start, acts, lambda s, _: s.history[-1, 0])[1])
    parts = {
        "plan, xla": plan([]), "plan, xla, unroll 5": plan(["cem.unroll=5"]),
        "plan, fused": plan(["cem.rollout=fused"]),
        "plan, fused, unroll 5": plan(["cem.rollout=fused", "cem.unroll=5"]),
        "MLP chain alone": chain, "sampling noise": noise,
        "rollouts, xla": iterations(xla_roll),
        "rollouts, carried": iterations(lambda s: carried.rollout_carried(fd, carried.Recursion(model.spec, jnp.tanh), start.history, s)[..., 0]),
        "rollouts, carried, unroll 5": iterations(
            lambda s: carried.rollout_carried(fd, carried.Recursion(model.spec, jnp.tanh, unroll=5), start.history, s)[..., 0]),
    }
    key = jax.random.PRNGKey(1)
    compiled = {n: jax.jit(f).lower(key).compile() for n, f in parts.items()}
    times = {n: [] for n in parts}
    for _ in range(a.repeats):
        for n, f in compiled.items():
            jax.block_until_ready(f(key))
            t0 = time.perf_counter()
            jax.block_until_ready(f(key))
            times[n].append(time.perf_counter() - t0)
    med = {n: statistics.median(t) for n, t in times.items()}
    print(f"{a.preset}: {c.iterations} x {c.population} x {c.horizon}, hidden {cfg.model.hidden}, "
          f"{jax.devices()[0].device_kind}, median of {a.repeats}")
    print("| part | ms | x the chain |\n| --- | ---: | ---: |")
    for n, m in med.items():
        print(f"| {n} | {1e3 * m:.1f} | {m / med['MLP chain alone']:.2f} |")


if __name__ == "__main__":
    main()
