"""CEM: the noise's statistics (Eq. 3) and the optimum of a problem with a closed-form answer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.plan import cem
from mjx_mbrl.core.config import CEMConfig


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.9])
def test_noise_marginals_and_lag1_correlation(gamma):
    N, H, A = 20000, 40, 2
    n = np.asarray(cem.correlated_noise(jax.random.PRNGKey(1), (N, H, A), gamma), np.float64)
    # N independent sequences: at each step the sample mean has std 1/sqrt(N), the sample variance
    # ~sqrt(2/N), and the lag-1 sample correlation ~(1 - gamma^2)/sqrt(N); allow 5 sigma.
    tol_mean, tol_var = 5 / np.sqrt(N), 5 * np.sqrt(2 / N)
    assert np.abs(n.mean(0)).max() < tol_mean
    assert np.abs(n.var(0) - 1).max() < tol_var
    for t in (0, 1, 10, H - 2):
        r = np.mean(n[:, t] * n[:, t + 1], 0)  # zero-mean, unit-variance marginals
        assert np.abs(r - gamma).max() < 5 * (1 - gamma**2) / np.sqrt(N) + tol_var, (t, r)


def test_cem_finds_the_closed_form_optimum():
    """Quadratic tracking through linear dynamics: the optimal open-loop sequence is a linear
    least-squares solution (x = Phi x0 + Gamma a stacked over the horizon)."""
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    Bm = np.array([[0.005], [0.1]])
    H, target, r = 12, np.array([1.0, 0.0]), 0.01
    x0 = np.array([0.0, 0.0])
    Phi = np.stack([np.linalg.matrix_power(A, t + 1) for t in range(H)])  # (H, 2, 2)
    Gamma = np.zeros((H, 2, H))
    for t in range(H):
        for k in range(t + 1):
            Gamma[t, :, k] = (np.linalg.matrix_power(A, t - k) @ Bm)[:, 0]
    # minimise sum_t |Phi_t x0 + Gamma_t a - target|^2 + r |a|^2
    M = np.concatenate([Gamma.reshape(H * 2, H), np.sqrt(r) * np.eye(H)])
    y = np.concatenate([(target - Phi @ x0).reshape(-1), np.zeros(H)])
    a_star = np.linalg.lstsq(M, y, rcond=None)[0]
    ret_star = -np.sum((M @ a_star - y) ** 2)

    Aj, Bj, tj = jnp.asarray(A, jnp.float32), jnp.asarray(Bm, jnp.float32), jnp.asarray(target, jnp.float32)
    step = lambda x, a: Aj @ x + Bj @ a
    reward = lambda x, a: -jnp.sum((x - tj) ** 2) - r * jnp.sum(a**2)
    cfg = CEMConfig(iterations=40, population=1000, elites=50, horizon=H, gamma=0.0, init_std=0.5, min_std=1e-5)
    low, high = jnp.full(1, -10.0), jnp.full(1, 10.0)
    planner = cem.CEM(cfg, step, reward, low, high)
    res = jax.jit(lambda k: planner.plan(planner.init(jnp.zeros((H, 1)), k), jnp.asarray(x0, jnp.float32),
                                         cem.knobs(cfg))[1])(jax.random.PRNGKey(0))
    ret = float(cem.sequence_return(step, reward, jnp.asarray(x0, jnp.float32), res.mean))
    # the least-squares optimum, scored by the planner's own return on the true system
    assert np.isclose(float(cem.sequence_return(step, reward, jnp.asarray(x0, jnp.float32),
                                                jnp.asarray(a_star[:, None], jnp.float32))), ret_star, rtol=1e-4)
    # within 0.5 % of the optimal return, and the plan within 0.05 of the optimal actions
    assert ret <= ret_star + 1e-4 and (ret_star - ret) < 5e-3 * abs(ret_star), (ret, ret_star)
    np.testing.assert_allclose(np.asarray(res.mean[:, 0]), a_star, atol=0.05)
    assert np.all(np.diff(np.asarray(res.elite_returns)) > -1e-3 * abs(ret_star))  # improves


def test_shift_warm_start():
    m = jnp.arange(10.0).reshape(5, 2)
    np.testing.assert_array_equal(np.asarray(cem.shift(m, 2)), [[4, 5], [6, 7], [8, 9], [8, 9], [8, 9]])


def test_the_gamma_knob_sets_the_sampling_correlation_at_every_lag():
    """One iteration whose reward is the first action alone: the elites are the samples with the
    largest n_0, so the elite mean at step t is E[n_t | n_0 large] = gamma^t E[n_0 | n_0 large]
    for the knob's gamma (the config's gamma is 0: a planner that ignored the knob would give 0).
    P = 20000, E = 2000: the elite mean's error is ~1/sqrt(E) = 0.022 against E[n_0 | top 10 %]
    = 1.755; the ratio is allowed 0.07 (3 sigma)."""
    H = 8
    cfg = CEMConfig(iterations=1, population=20000, elites=2000, horizon=H, gamma=0.0, init_std=0.01)
    step = lambda t, a: t + 1
    reward = lambda t, a: jnp.where(t == 1, a[0], 0.0)  # t: the state after the step
    planner = cem.CEM(cfg, step, reward, jnp.full(1, -100.0), jnp.full(1, 100.0))  # sigma = 1
    plan = jax.jit(lambda g: planner.plan(planner.init(jnp.zeros((H, 1)), jax.random.PRNGKey(0)), jnp.int32(0),
                                          cem.Knobs(g, jnp.int32(H), jnp.int32(1)))[1].mean[:, 0])
    for gamma in (0.3, 0.8):
        m = np.asarray(plan(jnp.float32(gamma)), np.float64)
        assert abs(m[0] - 1.755) < 0.07, m
        np.testing.assert_allclose(m / m[0], gamma ** np.arange(H), atol=0.07)
