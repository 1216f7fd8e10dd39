"""model.loss_rollout=fused (model/fused_loss.py: the multi-step loss's recursion as a Pallas
forward kernel and a hand-derived backward kernel) against the step-by-step reference
(`multi_step_loss` with rollout="step", plain autodiff of `Dynamics.step`). Pallas runs in
interpret mode here (no GPU): the kernels' own code (tiles, masks, both loops) executed by XLA.

Tolerances. Under float64 the fused loss and its gradients (every weight, and the start history)
are the reference's to ~1e-15 relative (measured <= 1e-15 on these sizes); rtol 1e-9 is asserted,
the carried loss's own tolerance in tests/test_dynamics.py (the folded normaliser rounds apart).
A dropped adjoint term (the relative yaw's, say) moves the gradients by 1e-2 or more."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.core.config import Config, ModelConfig
from mjx_mbrl.model import buffer as B
from mjx_mbrl.model import carried, losses, network, training

RTOL = 1e-9


def _problem(rng, activation="tanh", hidden=24, batch=5, n=6):
    """A Minitaur model (hidden not a power of 2, batch not a multiple of the kernels' block) with a
    non-trivial normaliser, and `_windows`."""
    model = network.Dynamics(network.MinitaurSpec.from_config(Config.smoke()), hidden=(hidden,),
                             activation=activation)
    mp = model.init(jax.random.PRNGKey(int(rng.integers(1 << 30))))
    dx, dy = model.in_dim, model.spec.delta_dim
    norm = network.Normalizer(jnp.asarray(rng.normal(size=dx) * 0.1), jnp.asarray(rng.uniform(0.5, 2, dx)),
                              jnp.asarray(rng.normal(size=dy) * 0.01), jnp.asarray(rng.uniform(0.01, 0.1, dy)))
    return model, mp.replace(norm=norm), _windows(rng, batch, n)


def _windows(rng, batch, n):
    """(hist0 (B, 4, 18), actions (B, n, 12), obs (B, n + 1, 18)): yaws near +-pi, so the
    predicted ones wrap."""
    def obs(shape):
        o = rng.normal(size=shape + (18,)) * 0.3
        o[..., 5] = rng.choice([-1.0, 1.0], shape) * (math.pi - rng.uniform(0, 0.05, shape))
        o[..., 6:14] += math.pi / 2
        o[..., 14:18] = rng.uniform(0, 2 * math.pi, shape + (4,))
        return o

    hist0, traj = obs((batch, 4)), obs((batch, n + 1))
    traj[:, 0] = hist0[:, -1]
    actions = rng.normal(size=(batch, n, 12)) * 0.5
    actions[..., 8:] = rng.uniform(0, 20, (batch, n, 4))
    return hist0, actions, traj


def _f64(tree):
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x, np.float64)), tree)


def _assert_trees_close(got, want, rtol):
    for (path, a), b in zip(jax.tree_util.tree_leaves_with_path(got), jax.tree.leaves(want)):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype, jax.tree_util.keystr(path)
        np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.max(np.abs(b)), err_msg=jax.tree_util.keystr(path))


@pytest.mark.parametrize("activation", ["tanh", "swish"])
def test_fused_loss_and_gradients_are_the_step_references_in_float64(activation):
    """Padded steps (`steps` < n), a `valid` mask, yaws that wrap: the loss, its gradient w.r.t.
    every weight and w.r.t. the start history (the adjoint the backward kernel carries to frame 0)."""
    rng = np.random.default_rng(5)
    model, mp, data = _problem(rng, activation)
    with jax.enable_x64(True):
        mp64, data = _f64(mp), [jnp.asarray(x) for x in data]
        valid = jnp.array([1.0, 0.0, 1.0, 1.0, 1.0])

        def loss(net, hist0, rollout):
            return losses.multi_step_loss(model, mp64.replace(net=net), hist0, *data[1:], valid=valid, steps=4,
                                          rollout=rollout)

        grad = lambda rollout: jax.jit(jax.value_and_grad(loss, (0, 1)), static_argnums=2)(mp64.net, data[0], rollout)
        (got, (g_net, g_hist)), (want, (w_net, w_hist)) = grad("fused"), grad("step")
        np.testing.assert_allclose(float(got), float(want), rtol=RTOL)
        _assert_trees_close(g_net, w_net, RTOL)
        _assert_trees_close(g_hist, w_hist, RTOL)
        assert np.max(np.abs(np.asarray(w_hist[1]))) == 0.0  # the masked window has no gradient
        # the predicted yaws crossed +-pi, so the wraps (and the relative yaw's adjoint) were exercised
        fd = carried.fold(mp64, jnp.float64)
        rec = carried.Recursion(model.spec, network._ACT[activation], jnp.float64)
        yaw = np.asarray(carried.carried(fd, rec, data[0], data[1])[0][..., 5])
        assert np.any(np.abs(np.diff(yaw, axis=0)) > math.pi)


def test_vmapped_over_models_the_fused_loss_is_each_models_alone():
    """vmap over 2 models (Pallas adds a grid dimension): each model's loss and gradient as alone."""
    rng = np.random.default_rng(6)
    model, mp, data = _problem(rng, batch=20)
    nets = jax.tree.map(lambda a, b: jnp.stack([a, b]), mp.net, model.init(jax.random.PRNGKey(9)).net)
    datas = [jnp.asarray(np.stack([x, x[::-1]])) for x in data]
    with jax.enable_x64(True):
        mp64, nets, datas = _f64(mp), _f64(nets), _f64(datas)
        one = jax.jit(jax.value_and_grad(lambda net, h, a, o: losses.multi_step_loss(
            model, mp64.replace(net=net), h, a, o, steps=5, rollout="fused")))
        both = jax.jit(jax.vmap(one))(nets, *datas)
        for m in range(2):
            alone = one(jax.tree.map(lambda x: x[m], nets), *(x[m] for x in datas))
            _assert_trees_close(jax.tree.map(lambda x: x[m], both), alone, 1e-12)


def test_bfloat16_products_round_as_the_carried_loss_does():
    """model.train_dtype=bfloat16: bfloat16 products, float32 accumulation, in the kernels too; the
    fused loss and gradient are the carried one's within bfloat16 rounding (gradients measured 5e-3
    apart in norm, 2e-2 asserted; float32: 3e-7 measured, 1e-5 asserted)."""
    rng = np.random.default_rng(7)
    model, mp, data = _problem(rng, hidden=32, batch=16)
    data = [jnp.asarray(x, jnp.float32) for x in data]
    for dtype, tol in (("float32", 1e-5), ("bfloat16", 2e-2)):
        m = dataclasses.replace(model, dtype=dtype)
        grad = lambda rollout: jax.jit(jax.value_and_grad(lambda net: losses.multi_step_loss(
            m, mp.replace(net=net), *data, rollout=rollout)))(mp.net)
        (got, g), (want, w) = grad("fused"), grad("carried")
        np.testing.assert_allclose(float(got), float(want), rtol=tol)
        for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(w)):
            assert np.linalg.norm(np.asarray(a - b)) <= tol * np.linalg.norm(np.asarray(b))


def test_a_training_phase_with_the_fused_loss_is_the_carried_ones():
    """`train` with model.loss_rollout=fused ends where loss_rollout=carried ends (10 Adam updates,
    float32: the two sum the first layer's products in other orders; the weights measured <= 6e-7
    apart relative to each array's largest, 1e-4 asserted)."""
    rng = np.random.default_rng(8)
    model, _, _ = _problem(rng, hidden=16)
    buf = B.empty(5, 30, 18, 12)
    for _ in range(5):
        obs = jnp.asarray(_windows(rng, 1, 30)[2][0], jnp.float32)  # (31, 18)
        buf = B.add_episode(buf, obs, jnp.asarray(rng.normal(size=(30, 12)) * 0.5, jnp.float32), 30)
    ends = {}
    for how in ("carried", "fused"):
        mcfg = ModelConfig(hidden=(16,), multi_step=4, batch_size=16, epochs=2, steps_per_epoch=5, val_windows=16,
                           loss_rollout=how)
        mcfg.check()
        state = training.init_train_state(model, mcfg, jax.random.PRNGKey(0))
        run = jax.jit(lambda s, mcfg=mcfg: training.train(model, mcfg, s, buf, jax.random.PRNGKey(1), training.Phase(3)))
        new, metrics = run(state)
        ends[how] = (new.params.net, metrics["val_loss"])
    _assert_trees_close(ends["fused"], ends["carried"], 1e-4)


def test_the_kernels_lower_to_triton_for_cuda_here(capsys):
    """benchmarks/lower_kernels.py at smoke size: the fused loss's value and gradient, vmapped over
    2 models, float32 and bfloat16, lowered for CUDA on this CPU-only machine (Pallas' Triton
    lowering refuses an op Triton cannot take), each lowering holding its two Triton kernels."""
    import importlib.util
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "lower_kernels.py"
    spec = importlib.util.spec_from_file_location("lower_kernels", path)
    lower = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lower)
    assert lower.main(["--preset", "smoke", "--models", "2"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r["dtype"], r["ok"], r["triton_calls"]) for r in rows] == [("float32", True, 2), ("bfloat16", True, 2)]
