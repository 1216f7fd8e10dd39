"""Replay buffer: windows never cross an episode boundary or a fall (property test); delayed
observations paired with the actions that moved them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.model import buffer as B


def tagged_buffer(rng, capacity, steps, episodes):
    """obs[e, t] = [episode id, t, ...], actions[e, t] = [episode id, t]; random lengths (falls)."""
    buf = B.empty(capacity, steps, 3, 2)
    lengths = []
    for e in range(episodes):
        length = int(rng.integers(0, steps + 1))
        t = np.arange(steps + 1, dtype=np.float32)
        obs = np.stack([np.full_like(t, e), t, rng.normal(size=steps + 1)], 1)
        acts = np.stack([np.full(steps, e, np.float32), t[:-1]], 1)
        buf = B.add_episode(buf, jnp.asarray(obs), jnp.asarray(acts), length)
        lengths.append(length)
    return buf, lengths


def test_windows_never_cross_boundaries():
    sample = jax.jit(B.sample_windows, static_argnums=(2, 3, 4))
    for trial in range(6):
        rng = np.random.default_rng(trial)
        capacity, steps = 5, 30
        episodes = int(rng.integers(1, 9))  # sometimes more than fit: the oldest are overwritten
        buf, lengths = tagged_buffer(rng, capacity, steps, episodes)
        kept = {e: lengths[e] for e in range(max(0, episodes - capacity), episodes)}
        for n in (1, 4, 12):
            mask = B.split_mask(buf, 1000, validation=False)
            hist, acts, obs, valid = sample(buf, jax.random.PRNGKey(trial * 10 + n), 256, n, 4, mask)
            hist, acts, obs, valid = map(np.asarray, (hist, acts, obs, valid))
            has_window = any(L >= n for L in kept.values())
            assert valid.all() == has_window and (valid.any() == has_window)
            if not has_window:
                continue
            for h, a, o in zip(hist, acts, obs):
                e, t0 = int(o[0, 0]), int(o[0, 1])
                assert e in kept and t0 + n <= kept[e]  # inside the episode, before its fall
                assert np.all(o[:, 0] == e) and np.all(a[:, 0] == e) and np.all(h[:, 0] == e)
                np.testing.assert_array_equal(o[:, 1], t0 + np.arange(n + 1))
                np.testing.assert_array_equal(a[:, 1], t0 + np.arange(n))
                np.testing.assert_array_equal(h[:, 1], np.maximum(t0 - 3 + np.arange(4), 0))


def test_sampling_is_uniform_over_windows():
    rng = np.random.default_rng(0)
    buf, lengths = tagged_buffer(rng, 3, 10, 3)
    buf = buf.replace(length=jnp.array([10, 4, 7]))
    n = 3
    mask = B.split_mask(buf, 1000, validation=False)
    _, _, obs, _ = B.sample_windows(buf, jax.random.PRNGKey(0), 40000, n, 1, mask)
    starts = [(int(e), int(t)) for e, t in np.asarray(obs[:, 0, :2])]
    windows = [(e, t) for e, L in enumerate([10, 4, 7]) for t in range(L - n + 1)]
    counts = np.array([starts.count(w) for w in windows])
    assert set(starts) == set(windows)
    expected = 40000 / len(windows)
    assert np.abs(counts - expected).max() < 5 * np.sqrt(expected)  # 5 sigma


def test_prior_weight_scales_the_older_episodes_windows():
    """Five episodes in a buffer of 4 (the oldest overwritten), the newest 2 the run's own: windows
    of the 2 older ones kept are drawn with weight 0.25, so each slot's share is its windows times
    its weight over the sum (lengths 10 / 4 / 7 / 9, n = 3: 8, 2, 5, 7 windows)."""
    rng = np.random.default_rng(1)
    buf, _ = tagged_buffer(rng, 4, 10, 5)
    lengths = {1: 10, 2: 4, 3: 7, 4: 9}  # episode id -> length; slot = id % 4
    buf = buf.replace(length=jnp.array([lengths[i] for i in (4, 1, 2, 3)]))
    w = B.own_weights(buf, 2, 0.25)
    np.testing.assert_array_equal(np.asarray(w), [1.0, 0.25, 0.25, 1.0])  # slots of ids 4, 1, 2, 3
    mask = B.split_mask(buf, 1000, validation=False)
    draws = 40000
    _, _, obs, _ = B.sample_windows(buf, jax.random.PRNGKey(3), draws, 3, 1, mask, weights=w)
    ids = np.asarray(obs[:, 0, 0]).astype(int)
    mass = {e: (L - 2) * (0.25 if e < 3 else 1.0) for e, L in lengths.items()}
    for e, m in mass.items():
        p = m / sum(mass.values())
        assert abs(np.mean(ids == e) - p) < 5 * np.sqrt(p * (1 - p) / draws), (e, np.mean(ids == e), p)


def test_capacity_holds_the_paper_protocol():
    """The paper preset's buffer keeps every transition of its 36 x 7.5 s protocol (paper: ~45,000
    control steps): filled with the protocol's episodes, nothing is overwritten."""
    from mjx_mbrl.core.config import Config

    cfg = Config.paper().validate()
    T = cfg.episode_steps
    buf = B.empty(cfg.buffer.capacity, T, 1, 1)
    add = jax.jit(B.add_episode)
    for e in range(cfg.loop.total_episodes):
        buf = add(buf, jnp.full((T + 1, 1), float(e)), jnp.zeros((T, 1)), T)
    assert int(buf.length.sum()) == 45000
    assert sorted(np.asarray(buf.obs[:, 0, 0]).astype(int).tolist()) == list(range(cfg.loop.total_episodes))


def test_validation_split_is_whole_episodes():
    rng = np.random.default_rng(0)
    buf, _ = tagged_buffer(rng, 10, 5, 10)
    val = np.asarray(B.split_mask(buf, 5, validation=True))
    train = np.asarray(B.split_mask(buf, 5, validation=False))
    ids = np.asarray(buf.obs[:, 0, 0]).astype(int)
    assert sorted(ids[val]) == [4, 9] and not np.any(val & train) and np.all(val | train)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delayed_observations_are_paired_with_the_actions_that_moved_them(delay):
    """An integrator x_{t+1} = x_t + a_t seen `delay` steps late (obs_t = x_{t-delay}, the reset
    state before the start): each stored transition's observed change is its paired action
    (zero before the first executed action shows), and loop.add_episodes stores those pairs."""
    from mjx_mbrl.learn import loop

    T = 20
    a = np.random.default_rng(delay).normal(size=(T, 2))
    x = np.concatenate([np.zeros((1, 2)), np.cumsum(a, 0)])  # x_0 .. x_T
    obs = x[np.maximum(np.arange(T + 1) - delay, 0)]
    paired = np.asarray(B.pair_actions(jnp.asarray(a), delay))
    moved = np.diff(obs, axis=0)  # obs_{t+1} - obs_t
    np.testing.assert_allclose(moved[delay:], paired[delay:], atol=1e-12)
    np.testing.assert_array_equal(moved[:delay], 0.0)
    buf = B.empty(2, T, 2, 2)
    rs = loop.RunState(buffer=buf, train=None, key=None, episodes=jnp.int32(0), env_steps=jnp.int32(0), knobs=None)
    eps = loop.Episode(obs=jnp.asarray(obs[None], jnp.float32), true_obs=jnp.asarray(obs[None], jnp.float32),
                       actions=jnp.asarray(a[None], jnp.float32), length=jnp.full((1,), T, jnp.int32),
                       fell=jnp.zeros(1, bool), qpos=jnp.zeros((1, T + 1, 1)), command=jnp.zeros((1, T, 8)))
    stored = loop.add_episodes(rs, eps, delay).buffer
    np.testing.assert_allclose(np.asarray(stored.actions[0]), paired, atol=1e-6)
    np.testing.assert_allclose(np.asarray(stored.obs[0]), obs, atol=1e-6)
