"""Where one CEM plan's time goes (issue 15), each part timed alone at the paper's sizes (5
iterations x 400 samples x 75 steps, MLP 100 -> 256 tanh -> 14): the whole plan, the MLP chain alone
(375 dependent steps of a (400, 100) batch), the sampling noise (5 x 75 x 400 x 12 normals; the
PRNG bits and the normal transform apart), the task reward alone. Median (min) of 15 runs.

    python benchmarks/plan_parts.py
"""

import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.plan import cem, controllers
from mjx_mbrl.core import tasks
from mjx_mbrl.sim import tg
from mjx_mbrl.model import dynamics as D
from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import Config


def timeit(f, *args, n=15):
    f = jax.jit(f)
    for _ in range(2):
        jax.block_until_ready(f(*args))
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t)
    return f"{1e3 * np.median(ts):7.1f} ms (min {1e3 * min(ts):.1f})"


def main():
    cfg = Config.paper().validate()
    c = cfg.cem
    model = D.build(cfg)
    mp = model.init(jax.random.PRNGKey(0))
    ctrl = controllers.model_controller(cfg, model, mp, *tg.action_bounds(cfg.robot))
    start = controllers.ModelState(jnp.zeros((cfg.robot.history, O.DIM)), jnp.zeros((), jnp.int32))
    mean = jnp.tile(tg.nominal_action(cfg.tg), (c.horizon, 1))
    knobs, planner = cem.knobs(c), ctrl.planner
    key = jax.random.PRNGKey(1)
    print(f"device: {jax.devices()[0].device_kind}")
    print("whole plan               ", timeit(lambda k: planner.plan(planner.init(mean, k), start, knobs)[1].mean, key))

    steps = c.iterations * c.horizon
    x = jax.random.normal(key, (c.population, 100))
    w1, w2 = 0.1 * jax.random.normal(key, (100, 256)), 0.1 * jax.random.normal(key, (256, 14))

    def chain(act):
        def body(h, _):
            return h.at[:, :14].add(0.01 * (act(h @ w1) @ w2)), None
        return lambda x: jax.lax.scan(body, x, None, length=steps)[0]

    print("MLP chain, tanh          ", timeit(chain(jnp.tanh), x))
    print("MLP chain, no activation ", timeit(chain(lambda h: h), x))
    shape = (c.iterations, c.horizon, c.population, 12)
    print("noise: normals           ", timeit(lambda k: jax.random.normal(k, shape), key))
    print("noise: PRNG bits only    ", timeit(lambda k: jax.random.bits(k, shape), key))
    u = jnp.linspace(-0.99, 0.99, int(np.prod(shape))).reshape(shape)
    print("noise: erf_inv only      ", timeit(jax.lax.erf_inv, u))
    h, a = jnp.zeros((c.population, cfg.robot.history, O.DIM)), jnp.zeros((c.population, 12))

    def rewards(h):
        def body(h, _):
            r = jax.vmap(lambda hh, aa: tasks.reward(hh, aa, 0.1, cfg.task, cfg.robot.control_dt)[0])(h, a)
            return h + 1e-6 * r[:, None, None], None
        return jax.lax.scan(body, h, None, length=steps)[0]

    print("task reward              ", timeit(rewards, h))


if __name__ == "__main__":
    main()
