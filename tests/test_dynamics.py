"""Dynamics model: Eq. 1-2 against a float64 NumPy re-implementation; learning known linear systems."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.model import buffer as B
from mjx_mbrl.model import losses, network, training
from mjx_mbrl.core.config import Config, ModelConfig

# -- an independent float64 NumPy version of the Minitaur model and Eq. 2 -----------------------


def np_wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def np_features(hist, action, low, high):
    frames = []
    for f in hist:
        frames.append(np.concatenate([f[0:5], [np_wrap(f[5] - hist[-1, 5])], f[6:14],
                                      np.sin(f[14:18]), np.cos(f[14:18])]))
    return np.concatenate(frames + [np.clip(action, low, high)])


def np_mlp(net, x):
    layers = sorted(net["params"], key=lambda k: int(k.split("_")[1]))
    for i, name in enumerate(layers):
        x = x @ np.asarray(net["params"][name]["kernel"], np.float64) + np.asarray(net["params"][name]["bias"], np.float64)
        if i < len(layers) - 1:
            x = np.tanh(x)
    return x


def np_multi_step(net, norm, hist0, actions, obs, spec):
    low, high = np.array(spec.action_low), np.array(spec.action_high)
    xm, xs, ym, ys = (np.asarray(v, np.float64) for v in (norm.x_mean, norm.x_std, norm.y_mean, norm.y_std))
    total = 0.0
    for h0, acts, ob in zip(hist0, actions, obs):
        h = np.array(h0, np.float64)
        terms = []
        for k in range(len(acts)):
            pred = np_mlp(net, (np_features(h, acts[k], low, high) - xm) / xs)
            true = ob[k + 1][:14] - ob[k][:14]
            true[5] = np_wrap(true[5])
            terms.append(np.sum(((true - ym) / ys - pred) ** 2))
            nxt = np.empty(18)
            nxt[:14] = h[-1][:14] + ym + ys * pred
            nxt[5] = np_wrap(nxt[5])
            nxt[14:] = (h[-1][14:] + np.clip(acts[k], low, high)[8:12] * spec.control_dt) % (2 * math.pi)
            h = np.concatenate([h[1:], nxt[None]])
        total += np.mean(terms)
    return total / len(hist0)


def random_data(rng, batch, n):
    def obs(shape):
        o = rng.normal(size=shape + (18,)) * 0.3
        o[..., 5] = rng.uniform(-math.pi, math.pi, shape)
        o[..., 6:14] += math.pi / 2
        o[..., 14:18] = rng.uniform(0, 2 * math.pi, shape + (4,))
        return o
    hist0 = obs((batch, 4))
    traj = obs((batch, n + 1))
    traj[:, 0] = hist0[:, -1]
    actions = rng.normal(size=(batch, n, 12)) * 0.5
    actions[..., 8:] = rng.uniform(0, 20, (batch, n, 4))
    return hist0, actions, traj


@pytest.fixture(scope="module")
def minitaur_model():
    cfg = Config.smoke()
    spec = network.MinitaurSpec.from_config(cfg)
    return network.Dynamics(spec, hidden=(16, 8))


@pytest.mark.parametrize("n", [1, 3, 20])
def test_multi_step_loss_matches_float64_numpy(minitaur_model, n):
    model = minitaur_model
    rng = np.random.default_rng(n)
    hist0, actions, traj = random_data(rng, 3, n)
    mp = model.init(jax.random.PRNGKey(n))
    dx, dy = model.in_dim, model.spec.delta_dim
    norm = network.Normalizer(jnp.asarray(rng.normal(size=dx) * 0.1), jnp.asarray(rng.uniform(0.5, 2, dx)),
                        jnp.asarray(rng.normal(size=dy) * 0.01), jnp.asarray(rng.uniform(0.01, 0.1, dy)))
    mp = mp.replace(norm=norm)
    want = np_multi_step(mp.net, norm, hist0, actions, traj, model.spec)
    with jax.enable_x64(True):
        mp64 = jax.tree.map(lambda x: jnp.asarray(np.asarray(x, np.float64)), mp)
        got = losses.multi_step_loss(model, mp64, jnp.asarray(hist0), jnp.asarray(actions), jnp.asarray(traj))
        assert got.dtype == jnp.float64
        np.testing.assert_allclose(float(got), want, rtol=1e-10)
        if n == 1:  # Eq. 2 with n = 1 is Eq. 1
            single = losses.single_step_loss(model, mp64, jnp.asarray(hist0), jnp.asarray(actions[:, 0]),
                                        jnp.asarray(traj[:, 1]))
            np.testing.assert_allclose(float(single), float(got), rtol=1e-12)
    # and in float32 the same to float32 precision
    got32 = losses.multi_step_loss(model, mp, jnp.asarray(hist0, jnp.float32), jnp.asarray(actions, jnp.float32),
                              jnp.asarray(traj, jnp.float32))
    np.testing.assert_allclose(float(got32), want, rtol=2e-3)


def test_unrolled_and_bfloat16_losses_against_float64(minitaur_model):
    """model.loss_unroll: the same sums as the plain recursion (float64, numpy's value); model
    train_dtype=bfloat16: the loss within a few bfloat16 roundings (2^-8 each) of float64 and
    further from it than float32's, so the products really are bfloat16; and `train` multiplies in
    bfloat16 exactly when asked to."""
    model = minitaur_model
    rng = np.random.default_rng(7)
    hist0, actions, traj = random_data(rng, 4, 20)
    mp = model.init(jax.random.PRNGKey(7))
    want = np_multi_step(mp.net, mp.norm, hist0, actions, traj, model.spec)
    with jax.enable_x64(True):
        mp64 = jax.tree.map(lambda x: jnp.asarray(np.asarray(x, np.float64)), mp)
        got = losses.multi_step_loss(model, mp64, *(jnp.asarray(x) for x in (hist0, actions, traj)), unroll=4)
        np.testing.assert_allclose(float(got), want, rtol=1e-10)
    data = [jnp.asarray(x, jnp.float32) for x in (hist0, actions, traj)]
    err32 = abs(float(losses.multi_step_loss(model, mp, *data)) - want)
    err16 = abs(float(losses.multi_step_loss(dataclasses.replace(model, dtype="bfloat16"), mp, *data)) - want)
    assert err32 < err16 < 4 * 2.0**-8 * want
    buf = linear_buffer(rng, 6, 40)
    plain = network.Dynamics(network.PlainSpec(obs_dim=4, act_dim=2), hidden=(8,))
    for dtype in ("float32", "bfloat16"):
        mcfg = ModelConfig(hidden=(8,), multi_step=3, batch_size=8, epochs=1, steps_per_epoch=2, val_windows=8,
                           train_dtype=dtype)
        state = training.init_train_state(plain, mcfg, jax.random.PRNGKey(0))
        jaxpr = str(jax.make_jaxpr(lambda s: training.train(plain, mcfg, s, buf, jax.random.PRNGKey(1), training.Phase(3)))(state))
        assert ("bf16" in jaxpr) == (dtype == "bfloat16")


def test_carried_loss_matches_float64_numpy_and_train_uses_it(monkeypatch):
    """model.loss_rollout=carried (a one-hidden-layer Minitaur model): the multi-step loss from
    the planner's carried rollout is numpy's float64 value, padded steps left out as `steps`
    says; its gradient is the step path's; and `train` rolls out through carried.carried exactly
    when asked, ending where the step path ends."""
    from mjx_mbrl.model import carried as carried_rollout

    cfg = Config.smoke()
    model = network.Dynamics(network.MinitaurSpec.from_config(cfg), hidden=(16,))
    rng = np.random.default_rng(3)
    hist0, actions, traj = random_data(rng, 3, 6)
    mp = model.init(jax.random.PRNGKey(3))
    dx, dy = model.in_dim, model.spec.delta_dim
    mp = mp.replace(norm=network.Normalizer(jnp.asarray(rng.normal(size=dx) * 0.1), jnp.asarray(rng.uniform(0.5, 2, dx)),
                                      jnp.asarray(rng.normal(size=dy) * 0.01), jnp.asarray(rng.uniform(0.01, 0.1, dy))))
    want = np_multi_step(mp.net, mp.norm, hist0, actions, traj, model.spec)
    want4 = np_multi_step(mp.net, mp.norm, hist0, actions[:, :4], traj[:, :5], model.spec)
    with jax.enable_x64(True):
        mp64 = jax.tree.map(lambda x: jnp.asarray(np.asarray(x, np.float64)), mp)
        data = [jnp.asarray(x) for x in (hist0, actions, traj)]
        loss = lambda net, carried, steps=None: losses.multi_step_loss(model, mp64.replace(net=net), *data, steps=steps,
                                                                  rollout="carried" if carried else "step")
        np.testing.assert_allclose(float(loss(mp64.net, True)), want, rtol=1e-9)  # the folded normaliser rounds apart
        np.testing.assert_allclose(float(loss(mp64.net, True, 4)), want4, rtol=1e-9)
        for a, b in zip(jax.tree.leaves(jax.grad(loss)(mp64.net, True)), jax.tree.leaves(jax.grad(loss)(mp64.net, False))):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-9, atol=1e-12)
    # train: windows of a Minitaur buffer, one phase each way
    buf = B.empty(5, 30, 18, 12)
    for e in range(5):
        obs = random_data(rng, 1, 30)[2][0]
        buf = B.add_episode(buf, jnp.asarray(obs, jnp.float32), jnp.asarray(rng.normal(size=(30, 12)) * 0.5, jnp.float32), 30)
    calls = []
    spy = lambda *a, **k: calls.append(1) or original(*a, **k)
    original = carried_rollout.carried
    monkeypatch.setattr(carried_rollout, "carried", spy)
    ends = {}
    for how in ("step", "carried"):
        mcfg = ModelConfig(hidden=(16,), multi_step=4, batch_size=16, epochs=2, steps_per_epoch=5, val_windows=16,
                           loss_rollout=how)
        state = training.init_train_state(model, mcfg, jax.random.PRNGKey(0))
        calls.clear()
        ends[how] = training.train(model, mcfg, state, buf, jax.random.PRNGKey(1), training.Phase(4))[0].params.net
        assert bool(calls) == (how == "carried")
    for a, b in zip(jax.tree.leaves(ends["step"]), jax.tree.leaves(ends["carried"])):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-3, atol=1e-5)


def test_multi_step_gradient_flows_through_recursion(minitaur_model):
    """The gradient of the last term alone reaches the weights through the predicted history: it
    differs from the gradient with the recursion cut (stop_gradient on the fed-back states)."""
    model = minitaur_model
    rng = np.random.default_rng(0)
    hist0, actions, traj = (jnp.asarray(x, jnp.float32) for x in random_data(rng, 2, 5))
    mp = model.init(jax.random.PRNGKey(0))
    g = jax.grad(lambda net: losses.multi_step_loss(model, mp.replace(net=net), hist0, actions, traj))(mp.net)

    def cut_loss(net):
        m = mp.replace(net=net)
        def one(h0, acts, ob):
            def body(h, k):
                pred = model.delta_normalized(m, h, acts[k])
                err = model.target_normalized(m, ob[k], ob[k + 1]) - pred
                nxt = model.spec.next_obs(h[-1], acts[k], m.norm.y_mean + m.norm.y_std * pred)
                return jax.lax.stop_gradient(jnp.concatenate([h[1:], nxt[None]], 0)), jnp.sum(err**2)
            return jnp.mean(jax.lax.scan(body, h0, jnp.arange(5))[1])
        return jnp.mean(jax.vmap(one)(hist0, actions, traj))

    g_cut = jax.grad(cut_loss)(mp.net)
    assert np.isclose(float(cut_loss(mp.net)), float(losses.multi_step_loss(model, mp, hist0, actions, traj)))
    diff = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(g_cut)))
    assert diff > 1e-4


# -- learning known linear systems ----------------------------------------------------------------

A = np.array([[0.995, 0.05, 0, 0], [-0.05, 0.995, 0, 0], [0, 0, 0.98, 0.1], [0, 0, -0.1, 0.98]])
Bm = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, 0.0], [0.0, 0.05]])


def simulate(x0, actions):
    xs = [x0]
    for a in actions:
        xs.append(A @ xs[-1] + Bm @ a)
    return np.array(xs)


def linear_buffer(rng, episodes, steps):
    buf = B.empty(episodes, steps, 4, 2)
    for e in range(episodes):
        acts = np.cumsum(rng.normal(size=(steps, 2)) * 0.3, 0) * 0.3  # smooth random inputs
        obs = simulate(rng.normal(size=4), acts)
        buf = B.add_episode(buf, jnp.asarray(obs, jnp.float32), jnp.asarray(acts, jnp.float32), steps)
    return buf


def fit(buf, n, hidden, epochs=40, seed=0):
    spec = network.PlainSpec(obs_dim=4, act_dim=2, history=1)
    model = network.Dynamics(spec, hidden=hidden)
    mcfg = ModelConfig(hidden=hidden, multi_step=n, batch_size=64, epochs=epochs, steps_per_epoch=50,
                       learning_rate=3e-3, val_every=5, val_windows=128)
    state = training.init_train_state(model, mcfg, jax.random.PRNGKey(seed))
    state, metrics = jax.jit(lambda s, b, k: training.train(model, mcfg, s, b, k, training.Phase(mcfg.multi_step)))(state, buf, jax.random.PRNGKey(seed + 1))
    return model, state, metrics


def long_horizon_error(model, mp, rng, horizon=50, trials=20):
    """Relative RMS error of 50-step open-loop predictions on fresh noiseless trajectories."""
    errs = []
    for _ in range(trials):
        acts = np.cumsum(rng.normal(size=(horizon, 2)) * 0.3, 0) * 0.3
        xs = simulate(rng.normal(size=4), acts)
        pred = network.open_loop(model, mp, jnp.asarray(xs[:1], jnp.float32), jnp.asarray(acts, jnp.float32))
        errs.append(np.sqrt(np.mean((np.asarray(pred) - xs[1:]) ** 2)) / np.sqrt(np.mean(xs[1:] ** 2)))
    return float(np.mean(errs))


def test_multi_step_training_recovers_linear_system():
    rng = np.random.default_rng(0)
    buf = linear_buffer(rng, 10, 200)
    model, state, metrics = fit(buf, n=5, hidden=())  # a linear model: the true class
    assert bool(metrics["held_out"])
    err = long_horizon_error(model, state.best, np.random.default_rng(99))
    # bound: 50-step open-loop error below 2 % of the state's RMS
    assert err < 0.02, err
    # the learned delta map is A - I, B up to the normalisation
    x = jnp.asarray(np.random.default_rng(5).normal(size=(8, 1, 4)), jnp.float32)
    a = jnp.asarray(np.random.default_rng(6).normal(size=(8, 2)), jnp.float32)
    pred = jax.vmap(lambda h, u: model.delta(state.best, h, u))(x, a)
    want = np.asarray(x[:, 0]) @ (A - np.eye(4)).T + np.asarray(a) @ Bm.T
    np.testing.assert_allclose(np.asarray(pred), want, atol=2e-3)


def test_n20_beats_n1_when_the_single_step_fit_is_imperfect():
    """Noisy observations of the linear system: the one-step least-squares fit is biased towards
    over-damped dynamics (errors in the regressors), so its errors compound over a long horizon;
    the model trained with n = 20 predicts the noiseless 50-step trajectory far better."""
    rng = np.random.default_rng(1)
    buf = B.empty(10, 200, 4, 2)
    for _ in range(10):
        acts = np.cumsum(rng.normal(size=(200, 2)) * 0.3, 0) * 0.3
        obs = simulate(rng.normal(size=4), acts) + 0.05 * rng.normal(size=(201, 4))
        buf = B.add_episode(buf, jnp.asarray(obs, jnp.float32), jnp.asarray(acts, jnp.float32), 200)
    m1, s1, _ = fit(buf, n=1, hidden=())
    m20, s20, _ = fit(buf, n=20, hidden=())
    e1 = long_horizon_error(m1, s1.best, np.random.default_rng(7))
    e20 = long_horizon_error(m20, s20.best, np.random.default_rng(7))
    assert e20 < 0.5 * e1, (e1, e20)


def test_finetuning_the_last_layer_reaches_the_least_squares_fit_of_the_kept_features():
    """model.finetune=last on a prior (random hidden layer, normaliser fitted to the data): the
    hidden layer and the normaliser stay as they were, and the output layer trained with the
    one-step loss reaches the float64 least-squares fit of the targets on the kept tanh features
    (the known optimum of a linear regression) within 1 %; "all" moves the hidden layer."""
    rng = np.random.default_rng(4)
    buf = linear_buffer(rng, 10, 200)
    spec = network.PlainSpec(obs_dim=4, act_dim=2, history=1)
    model = network.Dynamics(spec, hidden=(8,))
    mcfg = ModelConfig(hidden=(8,), multi_step=1, batch_size=1024, epochs=20, steps_per_epoch=100,
                       learning_rate=1e-2, val_every=5, val_windows=128, finetune="last")
    state = training.init_train_state(model, mcfg, jax.random.PRNGKey(0))
    train_mask = B.split_mask(buf, 5, validation=False)
    norm = training.fit_normalizer(model, buf, train_mask)
    prior = state.replace(params=state.params.replace(norm=norm), best=state.best.replace(norm=norm))
    run = jax.jit(lambda s, c: training.train(model, c, s, buf, jax.random.PRNGKey(1), training.Phase(1)), static_argnums=1)
    new, _ = run(prior, mcfg)
    before, after = prior.params.net["params"], new.params.net["params"]
    np.testing.assert_array_equal(np.asarray(after["Dense_0"]["kernel"]), np.asarray(before["Dense_0"]["kernel"]))
    np.testing.assert_array_equal(np.asarray(after["Dense_0"]["bias"]), np.asarray(before["Dense_0"]["bias"]))
    for a, b in zip(jax.tree.leaves(new.params.norm), jax.tree.leaves(norm)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the optimum: float64 least squares of the normalised targets on [tanh(W0 x + b0), 1]
    hist, act, nxt, valid = (np.asarray(x) for x in B.transitions(buf, 1, train_mask))
    hist, act, nxt = hist[valid].astype(np.float64), act[valid].astype(np.float64), nxt[valid].astype(np.float64)
    x = (np.concatenate([hist[:, 0], act], 1) - np.asarray(norm.x_mean)) / np.asarray(norm.x_std)
    y = (nxt - hist[:, 0] - np.asarray(norm.y_mean)) / np.asarray(norm.y_std)
    h = np.tanh(x @ np.asarray(before["Dense_0"]["kernel"], np.float64) + np.asarray(before["Dense_0"]["bias"]))
    h1 = np.concatenate([h, np.ones((len(h), 1))], 1)
    coef = np.linalg.lstsq(h1, y, rcond=None)[0]
    optimum = np.sum((h1 @ coef - y) ** 2) / len(y)
    out = new.params.net["params"]["Dense_1"]
    fitted = np.sum((h @ np.asarray(out["kernel"], np.float64) + np.asarray(out["bias"]) - y) ** 2) / len(y)
    start = prior.params.net["params"]["Dense_1"]
    initial = np.sum((h @ np.asarray(start["kernel"], np.float64) + np.asarray(start["bias"]) - y) ** 2) / len(y)
    assert optimum < 0.5 * initial  # the regression has something to find
    assert fitted <= 1.01 * optimum, (fitted, optimum, initial)
    moved, _ = run(prior, dataclasses.replace(mcfg, finetune="all", epochs=1))
    assert np.abs(np.asarray(moved.params.net["params"]["Dense_0"]["kernel"]) - np.asarray(before["Dense_0"]["kernel"])).max() > 1e-3


def test_an_ensembles_members_train_as_single_models_and_the_planner_sees_their_mean():
    """model.ensemble=3: member k after a training phase is exactly what one network trained from
    member k's initial weights with key split(key, 3)[k] becomes; the members differ; and the model
    step is the float64 mean of the members' networks (numpy), and so is the one network of their
    summed width that the planner runs (Dynamics.merged)."""
    rng = np.random.default_rng(2)
    buf = linear_buffer(rng, 10, 100)
    spec = network.PlainSpec(obs_dim=4, act_dim=2, history=1)
    model = network.Dynamics(spec, hidden=(8,), ensemble=3)
    mcfg = ModelConfig(hidden=(8,), multi_step=3, batch_size=32, epochs=3, steps_per_epoch=20,
                       learning_rate=3e-3, val_every=5, val_windows=64, ensemble=3)
    state = training.init_train_state(model, mcfg, jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    new, metrics = jax.jit(lambda s: training.train(model, mcfg, s, buf, key, training.Phase(3)))(state)
    single = dataclasses.replace(mcfg, ensemble=1)
    pick = lambda tree, k: jax.tree.map(lambda x: x[k], tree)
    for k, kk in enumerate(jax.random.split(key, 3)):
        one = training.init_train_state(model.member, single, jax.random.PRNGKey(0))
        one = one.replace(params=one.params.replace(net=pick(state.params.net, k)),
                          best=one.best.replace(net=pick(state.best.net, k)), opt_state=pick(state.opt_state, k))
        ref, _ = jax.jit(lambda s, kk: training.train(model.member, single, s, buf, kk, training.Phase(3)))(one, kk)
        for a, b in zip(jax.tree.leaves(pick(new.best.net, k)), jax.tree.leaves(ref.best.net)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-5)
        for a, b in zip(jax.tree.leaves(new.params.norm), jax.tree.leaves(ref.params.norm)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    kernels = np.asarray(new.best.net["params"]["Dense_1"]["kernel"])
    assert np.abs(kernels[0] - kernels[1]).max() > 1e-2 and np.abs(kernels[1] - kernels[2]).max() > 1e-2
    assert metrics["best_val_loss"].shape == ()
    h, a = rng.normal(size=(1, 4)), rng.normal(size=2)
    mp = new.best
    xm, xs, ym, ys = (np.asarray(v, np.float64) for v in (mp.norm.x_mean, mp.norm.x_std, mp.norm.y_mean, mp.norm.y_std))
    x = (np.concatenate([h[0], a]) - xm) / xs
    mean = np.mean([np_mlp(pick(mp.net, k), x) for k in range(3)], 0)
    got = model.step(mp, jnp.asarray(h, jnp.float32), jnp.asarray(a, jnp.float32))
    np.testing.assert_allclose(np.asarray(got[-1]), h[0] + ym + ys * mean, atol=1e-5)
    # what the planner runs (controllers.model_controller): the members as one network of 3 x 8 units
    one, merged = model.merged(mp)
    assert one.ensemble == 1 and one.hidden == (24,)
    got = one.step(merged, jnp.asarray(h, jnp.float32), jnp.asarray(a, jnp.float32))
    np.testing.assert_allclose(np.asarray(got[-1]), h[0] + ym + ys * mean, atol=1e-5)
