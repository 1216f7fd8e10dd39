"""The fused planner rollout (mjx_mbrl.fused) against the reference: `Dynamics.step` scanned per
sample (the XLA path of cem.CEM). Pallas runs in interpret mode here (no GPU), which executes the
kernel's own code (its tiles, masks, folded normaliser and loop) with XLA on the CPU.

Tolerance: the fused step folds the normaliser into the weights and sums the first layer per
frame, so float32 rounding differs from the reference by ~1e-7 relative per step; over a 24-step
rollout of a contracting random model that stays below 1e-5 (measured ~2e-6); 1e-4 is asserted."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.plan import cem, controllers
from mjx_mbrl.model import fused
from mjx_mbrl.sim import tg
from mjx_mbrl.model import network
from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import ConfigError

from kernel_model import model_and_history

H, P = 24, 50  # P not a multiple of the block: padding is exercised


@pytest.fixture(scope="module")
def problem(cfg):
    """A model with a non-trivial normaliser, a start history whose yaw crosses +-pi, and samples."""
    model, mp, hist, key = model_and_history(cfg)
    low, high = tg.action_bounds(cfg.robot)
    samples = low + (high - low) * jax.random.uniform(key, (P, H, 12))
    return model, mp, controllers.ModelState(hist, jnp.int32(7)), samples, (low, high)


def _reference(model, mp, state, samples):
    step = lambda s, a: controllers.ModelState(model.step(mp, s.history, a), s.t + 1)
    return jax.vmap(lambda a: jax.lax.scan(lambda s, x: (step(s, x),) * 2, state, a)[1])(samples)


@pytest.mark.parametrize("kernel, block, unroll", [("scan", 16, 1), ("scan", 16, 5), ("pallas", 16, 1), ("pallas", 32, 1)])
def test_fused_rollout_equals_the_model_step(problem, kernel, block, unroll):
    model, mp, state, samples, _ = problem
    ref = _reference(model, mp, state, samples)
    out = jax.jit(fused.model_rollout(model, mp, kernel, block=block, unroll=unroll))(state, samples)
    assert out.history.shape == ref.history.shape == (P, H, 4, O.DIM)
    np.testing.assert_array_equal(out.t, ref.t)
    np.testing.assert_allclose(out.history, ref.history, atol=1e-4, rtol=0)
    # the wraps happened on both sides: yaw crossed +-pi, phases wrapped past 2 pi
    assert np.ptp(np.asarray(ref.history[..., O.YAW])) > 6.0
    assert np.asarray(ref.history[..., O.PHASES]).max() < 2 * np.pi


@pytest.mark.parametrize("kernel", ["scan", "pallas"])
def test_an_ensemble_rolls_out_as_its_members_mean(problem, cfg, kernel):
    """model.ensemble=3 (the fast preset's): the fused rollout predicts what `Dynamics.step` of the
    ensemble predicts, the mean of its three members' deltas (each member its own weights)."""
    _, mp1, state, samples, _ = problem
    model = network.build(cfg.override(["model.ensemble=3"]).validate())
    mp = model.init(jax.random.PRNGKey(11)).replace(norm=mp1.norm)
    w = np.asarray(mp.net["params"]["Dense_1"]["kernel"])
    assert np.abs(w[0] - w[1]).max() > 1e-2  # the members differ
    ref = _reference(model, mp, state, samples)
    out = jax.jit(fused.model_rollout(model, mp, kernel))(state, samples)
    np.testing.assert_allclose(out.history, ref.history, atol=1e-4, rtol=0)
    one = _reference(model.member, mp.replace(net=jax.tree.map(lambda x: x[0], mp.net)), state, samples)
    assert np.abs(np.asarray(out.history - one.history)).max() > 1e-2  # not member 0 alone


def _wrapped(d):
    """Differences of the 14 physical components, yaw's taken across +-pi."""
    return d.at[..., O.YAW].set(jnp.mod(d[..., O.YAW] + jnp.pi, 2 * jnp.pi) - jnp.pi)


def test_bfloat16_products_err_within_their_precision(problem):
    """bfloat16 products (float32 accumulation) against the float32 reference: at least 100x the
    float32 path's error (the option takes effect), and within bfloat16's precision (2^-8 a
    rounding): after one step within 2^-5 of the largest one-step change of each component (a
    few roundings), after 24 within 2^-2 (no blow-up; measured 1.3 % and 7.7 % on this model)."""
    model, mp, state, samples, _ = problem
    ref = np.asarray(_reference(model, mp, state, samples).history[:, :, -1, :14])
    err = lambda dt: np.abs(np.asarray(_wrapped(jnp.asarray(
        jax.jit(fused.model_rollout(model, mp, "scan", dtype=dt))(state, samples).history[:, :, -1, :14] - ref))))
    e16, e32 = err(jnp.bfloat16), err(jnp.float32)
    start = np.broadcast_to(np.asarray(state.history[-1, :14]), (P, 1, 14))
    change = np.abs(np.asarray(_wrapped(jnp.asarray(np.diff(np.concatenate([start, ref], 1), axis=1))))).max(axis=(0, 1))
    assert e16.max() > 100 * e32.max()
    assert (e16[:, 0] / change).max() < 2**-5 and (e16[:, -1] / change).max() < 2**-2


def test_fused_rollout_with_a_longer_state_history(problem):
    """A planner state that keeps 7 observations (a yaw-rate window longer than the model's 4):
    the fused rollout feeds the model the newest 4 and shifts all 7, as stepping the model does."""
    model, mp, state, samples, _ = problem
    older = state.history[:3] + 0.1
    long = controllers.ModelState(jnp.concatenate([older, state.history]), state.t)
    f = model.spec.history

    def step(s, a):
        new = model.step(mp, s.history[-f:], a)[-1]
        return controllers.ModelState(jnp.concatenate([s.history[1:], new[None]]), s.t + 1)
    ref = jax.vmap(lambda a: jax.lax.scan(lambda s, x: (step(s, x),) * 2, long, a)[1])(samples)
    out = jax.jit(fused.model_rollout(model, mp, "scan"))(long, samples)
    assert out.history.shape == ref.history.shape == (P, H, 7, O.DIM)
    np.testing.assert_allclose(out.history, ref.history, atol=1e-4, rtol=0)


def test_model_controller_with_the_fused_rollout_plans_as_the_xla_one(cfg):
    """cem.rollout=fused through controllers.model_controller (the path `train` takes; the scan
    kernel on a CPU): the same plan as cem.rollout=xla from the same key."""
    model = network.build(cfg)
    mp = model.init(jax.random.PRNGKey(5))
    low, high = tg.action_bounds(cfg.robot)
    start = controllers.ModelState(jnp.zeros((cfg.state_frames, O.DIM)), jnp.int32(0))
    mean = jnp.tile(tg.nominal_action(cfg.tg), (cfg.cem.horizon, 1))
    plans = []
    for rollout in ("xla", "fused", "fused_sample", "fused_plan"):  # both run as fused off a GPU
        c = cfg.override([f"cem.rollout={rollout}"]).validate()
        planner = controllers.model_controller(c, model, mp, low, high).planner
        assert planner.whole_plan is None and (planner.batch_rollout is None) == (rollout == "xla")
        plans.append(jax.jit(lambda k: planner.plan(planner.init(mean, k), start, cem.knobs(c.cem))[1])(jax.random.PRNGKey(1)))
    for p in plans[1:]:
        np.testing.assert_allclose(p.elite_returns, plans[0].elite_returns, rtol=1e-5)
        np.testing.assert_allclose(p.mean, plans[0].mean, atol=1e-5)


def test_fused_plan_has_the_same_elites_on_the_same_noise(problem, cfg):
    """A whole CEM plan (3 iterations) through the fused Pallas rollout and through the reference,
    same key: each iteration's elite set is the same, so the plans agree to rounding."""
    import dataclasses

    model, mp, state, samples, (low, high) = problem
    c = dataclasses.replace(cfg.cem, horizon=H, population=P, elites=8, iterations=3)
    reward = controllers.task_reward(cfg)
    step = lambda s, a: controllers.ModelState(model.step(mp, s.history, a), s.t + 1)
    ref = cem.CEM(c, step, reward, low, high)
    fast = cem.CEM(c, step, reward, low, high, fused.model_rollout(model, mp, "pallas", block=16))
    knobs = cem.knobs(c)
    ps = ref.init(jnp.tile(tg.nominal_action(cfg.tg), (H, 1)), jax.random.PRNGKey(3))
    (_, a), (_, b) = jax.jit(ref.plan)(ps, state, knobs), jax.jit(fast.plan)(ps, state, knobs)
    np.testing.assert_allclose(b.elite_returns, a.elite_returns, rtol=1e-5)
    np.testing.assert_allclose(b.mean, a.mean, atol=1e-5)
    np.testing.assert_allclose(b.std, a.std, atol=1e-5)
    # and the returns of one batch of samples rank alike
    ra = jax.vmap(lambda x: cem.sequence_return(step, reward, state, x))(samples)
    r = jax.vmap(jax.vmap(reward))(fused.model_rollout(model, mp, "pallas", block=16)(state, samples), samples)
    np.testing.assert_allclose(r.sum(1), ra, rtol=1e-5)
    assert set(np.argsort(-np.asarray(ra))[:8]) == set(np.argsort(-np.asarray(r.sum(1)))[:8])


@pytest.mark.parametrize("block, gamma, chunk", [(16, 0.5, None), (64, 0.8, 16)])
def test_the_sampling_kernel_plans_as_the_reference(problem, cfg, block, gamma, chunk):
    """The second design (cem.rollout=fused_sample on a GPU; the kernel interpreted here): an
    iteration's samples drawn inside the kernel from the raw draw, the noise's recurrence in its
    time loop, then rolled out (the hidden layer whole, or in slices of 16 of its 32 units). A
    whole plan of 3 iterations from the same key, with the knob's gamma (not the config's): the
    same elites, so the same plan as the XLA path to rounding."""
    import dataclasses

    model, mp, state, _, (low, high) = problem
    c = dataclasses.replace(cfg.cem, horizon=H, population=P, elites=8, iterations=3)
    reward = controllers.task_reward(cfg)
    step = lambda s, a: controllers.ModelState(model.step(mp, s.history, a), s.t + 1)
    ref = cem.CEM(c, step, reward, low, high)
    fast = cem.CEM(c, step, reward, low, high, sample_rollout=fused.model_sampler(model, mp, block=block, interpret=True,
                                                                                   chunk=chunk))
    knobs = cem.knobs(c).replace(gamma=jnp.float32(gamma))
    ps = ref.init(jnp.tile(tg.nominal_action(cfg.tg), (H, 1)), jax.random.PRNGKey(3))
    (_, a), (_, b) = jax.jit(ref.plan)(ps, state, knobs), jax.jit(fast.plan)(ps, state, knobs)
    np.testing.assert_allclose(b.elite_returns, a.elite_returns, rtol=1e-5)
    for x, y in ((b.mean, a.mean), (b.std, a.std), (b.best, a.best)):
        np.testing.assert_allclose(x, y, atol=1e-5)


def test_fused_config_is_checked(cfg):
    with pytest.raises(ConfigError, match="one hidden layer"):
        cfg.override(["cem.rollout=fused", "model.hidden=32,32"]).validate()
    with pytest.raises(ConfigError, match="fused_block"):
        cfg.override(["cem.fused_block=24"]).validate()
    with pytest.raises(ConfigError, match="cem.rollout"):
        cfg.override(["cem.rollout=triton"]).validate()
