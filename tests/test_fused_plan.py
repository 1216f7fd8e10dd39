"""The whole CEM plan in one Pallas kernel (plan/fused_plan.py, cem.rollout=fused_plan on a GPU)
against the reference: `cem.CEM.plan` with the XLA rollout (`Dynamics.step` scanned per sample)
from the same key, so from the same raw draws. The kernel runs in Pallas' interpreter here (no
GPU), which executes its own code: the noise recurrence, the rollout, the rewards, the rank
counting and the elite statistics.

Tolerance (float32): the kernel sums the rewards step by step and the elites tile by tile, the XLA
plan by reductions, and the rollout's rounding differs as in tests/test_fused.py; on these models
the plans differ by ~2e-7 of their size (measured: mean 3.8e-6 on values up to 22, std 9.5e-7
on up to 9, elite returns 1.9e-6 on up to 19). Asserted: 1e-5 relative plus 1e-5 absolute, where a different elite set
would move the mean by ~1e-1."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.core.config import ConfigError
from mjx_mbrl.model import network
from mjx_mbrl.plan import cem, controllers, fused_plan
from mjx_mbrl.sim import tg

from kernel_model import model_and_history

H, P, E, I = 24, 50, 8, 3  # P: not a power of 2 nor a multiple of a block
FIELDS = ("mean", "std", "best", "best_return", "elite_returns")


@pytest.fixture(scope="module")
def problem(cfg):
    """A model with a non-trivial normaliser, a start history whose yaw crosses +-pi, the two
    planners (the kernel interpreted), a warm start."""
    model, mp, hist, _ = model_and_history(cfg)
    low, high = tg.action_bounds(cfg.robot)
    c = dataclasses.replace(cfg.cem, horizon=H, population=P, elites=E, iterations=I)
    step = lambda s, a: controllers.ModelState(model.step(mp, s.history, a), s.t + 1)
    ref = cem.CEM(c, step, controllers.task_reward(cfg), low, high)
    whole = lambda **kw: fused_plan.model_planner(model, mp, cfg.task, interpret=True, **kw)
    fast = dataclasses.replace(ref, whole_plan=whole())
    ps = ref.init(jnp.tile(tg.nominal_action(cfg.tg), (H, 1)), jax.random.PRNGKey(3))
    return ref, fast, ps, controllers.ModelState(hist, jnp.int32(7)), cem.knobs(c), whole


def _plans(problem, knobs=None, ps=None, elites=E, **settings):
    ref, fast, ps0, state, knobs0, whole = problem
    fast = dataclasses.replace(ref, whole_plan=whole(**settings)) if settings else fast
    ref, fast = (dataclasses.replace(x, config=dataclasses.replace(x.config, elites=elites)) for x in (ref, fast))
    args = (ps if ps is not None else ps0, state, knobs if knobs is not None else knobs0)
    return jax.jit(ref.plan)(*args)[1], jax.jit(fast.plan)(*args)[1]


def _assert_same(a, b):
    for f in FIELDS:
        np.testing.assert_allclose(getattr(b, f), getattr(a, f), rtol=1e-5, atol=1e-5, err_msg=f)


@pytest.mark.parametrize("knobs, settings", [(dict(), dict()), (dict(gamma=0.8, horizon=17, iterations=2), dict()),
                                             (dict(), dict(block=32, tile=16)), (dict(), dict(elites=P))],
                         ids=["config", "knobs", "tiles", "all-elected"])
def test_the_kernel_plans_as_the_xla_plan(problem, knobs, settings):
    """The config's knobs (4 blocks of 16 rolled out, the last with 14 padded samples; one
    64-sample tile ranked); a plan with gamma 0.8, 17 of its 24 steps rewarded and 2 of its 3
    iterations run (the third's elite return NaN, its draw unused); blocks of 32 and 16-sample
    tiles (4 x 4 ranking tiles); every sample an elite (and no padded one: they return -inf)."""
    k = problem[4].replace(**{n: jnp.asarray(v, getattr(problem[4], n).dtype) for n, v in knobs.items()})
    a, b = _plans(problem, k, **settings)
    _assert_same(a, b)
    ran = int(k.iterations)
    assert np.isnan(np.asarray(b.elite_returns[ran:])).all() and np.isfinite(np.asarray(b.elite_returns[:ran])).all()
    assert np.ptp(np.asarray(a.elite_returns[:ran])) > 1e-2  # the iterations improved: not a fixed point


def test_ties_go_to_the_lower_index_as_in_top_k(problem):
    """Horizon knob 0: every return is 0, a tie of the whole population; lax.top_k then elects the
    first E samples, and so must the kernel's rank count (the best sample is sample 0)."""
    a, b = _plans(problem, problem[4].replace(horizon=jnp.int32(0)))
    assert float(a.best_return) == 0.0 and np.asarray(a.elite_returns[0]) == 0.0
    _assert_same(a, b)


def test_the_std_floor_binds_as_in_the_xla_plan(problem, cfg):
    """A warm start whose first 6 actions have a spread far below the floor (min_std of the half
    range), one iteration: the elites' std there is floored, elsewhere it is their own."""
    ref, _, ps, _, knobs, _ = problem
    low, high = tg.action_bounds(cfg.robot)
    floor = np.asarray(cfg.cem.min_std * 0.5 * (high - low))
    ps = ps.replace(std=ps.std.at[:, :6].set(1e-7))
    a, b = _plans(problem, knobs.replace(iterations=jnp.int32(1)), ps)
    _assert_same(a, b)
    np.testing.assert_array_equal(np.asarray(b.std[:, :6]), np.broadcast_to(floor[:6], (H, 6)))
    assert (np.asarray(b.std[:, 6:]) > floor[6:]).mean() > 0.5


def test_vmapped_plans_are_the_kernels_grid_and_equal_each_alone(problem):
    """Three plans vmapped (each its own key and start: one program each) give what each gives alone."""
    _, fast, ps, state, knobs, _ = problem
    keys = jax.random.split(jax.random.PRNGKey(9), 3)
    pss = jax.vmap(lambda k: ps.replace(key=k))(keys)
    states = jax.vmap(lambda d: state.replace(history=state.history + d, t=state.t + jnp.int32(d * 100)))(
        jnp.array([0.0, 0.05, 0.1]))
    plan = jax.jit(fast.plan)
    together = jax.jit(jax.vmap(fast.plan, in_axes=(0, 0, None)))(pss, states, knobs)[1]
    for j in range(3):
        alone = plan(jax.tree.map(lambda x: x[j], pss), jax.tree.map(lambda x: x[j], states), knobs)[1]
        for f in FIELDS:
            np.testing.assert_allclose(getattr(together, f)[j], getattr(alone, f), rtol=1e-6, atol=1e-6, err_msg=f)
    assert np.abs(np.asarray(together.mean[0] - together.mean[1])).max() > 1e-2  # the plans differ


def test_bfloat16_products_plan_close_to_float32(problem):
    """cem.fused_dtype=bfloat16 in the kernel: the first iteration's mean elite return within 2 %
    of float32's (the same draws; bfloat16's 2^-8 roundings move returns, and so elites, a little)."""
    ref, _, ps, state, knobs, whole = problem
    out = [jax.jit(dataclasses.replace(ref, whole_plan=whole(dtype=d)).plan)(ps, state, knobs)[1]
           for d in (jnp.float32, jnp.bfloat16)]
    e32, e16 = (float(o.elite_returns[0]) for o in out)
    assert e16 != e32 and abs(e16 - e32) < 0.02 * abs(e32)


def test_other_tasks_are_refused_in_one_line(cfg):
    """cem.rollout=fused_plan rewards the tracking tasks only: any other is refused in one line
    naming it, by the config and by the kernel's builder. (Off a GPU the controller plans as
    cem.rollout=fused: tests/test_fused.py.)"""
    model = network.build(cfg)
    mp = model.init(jax.random.PRNGKey(5))
    for task in ("backward", "speed:0.4"):
        cfg.override(["cem.rollout=fused_plan", f"task.name={task}"]).validate()
    with pytest.raises(ConfigError, match=r"fused_plan .*forward, backward, speed:<v>.*'turn_left'") as e:
        cfg.override(["cem.rollout=fused_plan", "task.name=turn_left"]).validate()
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="turn_left_heading"):
        fused_plan.model_planner(model, mp, cfg.override(["task.name=turn_left_heading"]).task)
