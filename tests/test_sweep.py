"""Sweeps: padded shapes equal unpadded ones, a grid equals its runs done one at a time, sharding
over 4 forced host devices (and a kill-and-resume across device counts) changes nothing."""

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_driver import spawn

from mjx_mbrl.model import buffer as B
from mjx_mbrl.plan import cem
from mjx_mbrl.cli import main as cli
from mjx_mbrl.model import network, training
from mjx_mbrl.learn import loop
from mjx_mbrl.io import checkpoint as C
from mjx_mbrl.io import results
from mjx_mbrl.run import runner, sweep
from mjx_mbrl.run.host import Options
from mjx_mbrl.core.config import CEMConfig, Config, ConfigError, ModelConfig
from mjx_mbrl.core.metrics import METRICS

pytestmark = pytest.mark.equality  # every test here compares runs (see conftest --isa)



# -- padding and masking --------------------------------------------------------------------------


def _toy_problem():
    A = jnp.array([[1.0, 0.1], [0.0, 1.0]])
    Bm = jnp.array([[0.005], [0.1]])
    step = lambda x, a: A @ x + Bm @ a
    reward = lambda x, a: -jnp.sum((x - jnp.array([1.0, 0.0])) ** 2) - 0.01 * jnp.sum(a**2)
    return step, reward, jnp.zeros(2), jnp.full(1, -3.0), jnp.full(1, 3.0)


@pytest.mark.parametrize("gamma", [0.0, 0.5])
def test_padded_horizon_and_iterations_plan_equals_unpadded(gamma):
    step, reward, x0, low, high = _toy_problem()
    small = CEMConfig(iterations=3, population=64, elites=8, horizon=50, gamma=gamma)
    big = CEMConfig(iterations=5, population=64, elites=8, horizon=75, gamma=0.9)
    key = jax.random.PRNGKey(4)
    warm = jnp.linspace(-1, 1, 75)[:, None]
    p_small, p_big = cem.CEM(small, step, reward, low, high), cem.CEM(big, step, reward, low, high)
    ref = jax.jit(lambda k: p_small.plan(p_small.init(warm[:50], k), x0, cem.knobs(small))[1])(key)
    knobs = cem.Knobs(jnp.float32(gamma), jnp.int32(50), jnp.int32(3))
    pad = jax.jit(lambda k, n: p_big.plan(p_big.init(warm, k), x0, n)[1])(key, knobs)
    np.testing.assert_allclose(np.asarray(pad.mean[:50]), np.asarray(ref.mean), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(pad.std[:50]), np.asarray(ref.std), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(float(pad.best_return), float(ref.best_return), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(pad.elite_returns[:3]), np.asarray(ref.elite_returns), rtol=1e-6)
    assert np.all(np.isnan(np.asarray(pad.elite_returns[3:])))
    # the warm start of a padded plan repeats the last planned step (49), as the unpadded one does
    np.testing.assert_array_equal(np.asarray(cem.shift(pad.mean, 12, 50)[:50]), np.asarray(cem.shift(ref.mean, 12)))


def _linear_buffer():
    rng = np.random.default_rng(0)
    buf = B.empty(6, 60, 3, 1)
    for e in range(6):
        acts = rng.normal(size=(60, 1))
        obs = np.cumsum(rng.normal(size=(61, 3)), 0) * 0.1
        buf = B.add_episode(buf, jnp.asarray(obs, jnp.float32), jnp.asarray(acts, jnp.float32), 60 - 7 * (e % 2))
    return buf


def test_padded_multi_step_training_equals_unpadded():
    """n = 3 trained inside windows padded to 8 steps equals training with n = 3 (same draws, the
    padding masked out of the loss and its gradients)."""
    buf = _linear_buffer()
    model = network.Dynamics(network.PlainSpec(obs_dim=3, act_dim=1, history=2), hidden=(16,))
    kw = dict(hidden=(16,), batch_size=32, epochs=3, steps_per_epoch=10, val_every=3, val_windows=32)
    m3, m8 = ModelConfig(multi_step=3, **kw), ModelConfig(multi_step=8, **kw)
    state = training.init_train_state(model, m3, jax.random.PRNGKey(0))
    key = jax.random.PRNGKey(1)
    ref, mref = jax.jit(lambda s: training.train(model, m3, s, buf, key, training.Phase(3)))(state)
    pad, mpad = jax.jit(lambda s, n: training.train(model, m8, s, buf, key, training.Phase(n)))(state, jnp.int32(3))
    np.testing.assert_allclose(np.asarray(mpad["val_loss"]), np.asarray(mref["val_loss"]), rtol=1e-5)
    for a, b in zip(jax.tree.leaves(pad.best), jax.tree.leaves(ref.best)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


# -- grids --------------------------------------------------------------------------------------


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def _eval_keys(seed0, s, e):
    base = jax.random.fold_in(jax.random.PRNGKey(seed0), 88_888)
    return jax.random.fold_in(jax.random.fold_in(base, s), e)


def test_planner_grid_equals_runs_one_at_a_time(smoke_run, tmp_path):
    """A 2 x 2 grid (gamma x iterations) x 2 seeds, one graph padded to 2 iterations: each setting's
    rows equal its episodes run alone, exactly. Equal by construction: the reference goes through
    the sweep job's own compiled episode function at the grid's batch width (8), every lane given
    that one setting's knobs, its training seed's model and keys derived here from the seeds, so
    what differs from the sweep is only data that reaches the program as arguments (a lane's
    result depends on its own inputs alone). A wrong setting, seed or key in any lane changes its
    row. Other widths or shapes would be other programs, whose last-bit rounding a closed loop
    (contacts, elite selection) turns into another gait on another CPU; that a padded plan equals
    the unpadded one is checked where it is exact, on the toy problem above."""
    out_run, _ = smoke_run
    trained, rs, _ = runner.load_run(out_run)
    grid = sweep.parse_grid(trained, ["gamma=0.2,0.8", "iterations=1,2"], "planner")
    assert len(grid.settings) == 4
    res = sweep.planner(grid, out_run, seeds=2, episodes=1, opts=Options(tmp_path / "sw", progress=False))
    rows = [json.loads(l) for l in (tmp_path / "sw" / "metrics.jsonl").read_text().splitlines()]
    (static, idx), = sweep.groups(grid)
    assert idx == [0, 1, 2, 3] and static.cem.iterations == 2
    job = sweep.PlannerJob(grid, out_run, 2, 1, Options(tmp_path / "ref", seed=0), True)
    episodes_fn, metrics_fn = job._prepared(0)[4:]
    seeds = jnp.array([0, 1] * 4)
    params = jax.tree.map(lambda x: x[seeds], rs.train.best)
    keys = jax.vmap(lambda s: _eval_keys(0, s, 0))(seeds)
    for i, setting in enumerate(grid.settings):
        knobs = jax.tree.map(lambda x: jnp.broadcast_to(x, (8,) + x.shape), loop.knobs(setting))
        eps = episodes_fn(params, knobs, keys)
        m = jax.tree.map(np.asarray, metrics_fn(jax.tree.map(lambda x: x[:, None], eps)))
        for s in range(2):
            row = next(r for r in rows if r["setting"] == i and r["seed"] == s)
            assert row["cem.gamma"] == setting.cem.gamma and row["cem.iterations"] == setting.cem.iterations
            lane = 2 * i + s  # the sweep's lane of (setting i, seed s): settings-major
            for k in ("return", "tracking_error", "mean_speed", "smoothness"):
                assert row[k] == round(float(m[k][lane, 0]), METRICS[k]), (i, s, k)
    assert {"results.csv", "summary.csv", "table.md"} <= set(res["files"])
    assert len(_read_csv(tmp_path / "sw" / "results.csv")) == 8
    summary = _read_csv(tmp_path / "sw" / "summary.csv")
    for srow in summary:
        mine = [r for r in rows if r["setting"] == int(srow["setting"])]
        np.testing.assert_allclose(float(srow["return_mean"]), np.mean([r["return"] for r in mine]), atol=2e-5)


LEARNING_GRID = ["--each", "--grid", "n=1", "--grid", "tg=false"]


@pytest.fixture(scope="module")
def learning_sweep(tmp_path_factory):
    """The smoke config (n = 3) with n = 1 (padded to 3 steps) and without the TG, x 2 seeds."""
    base = Config.smoke().validate()
    grid = sweep.parse_grid(base, ["n=1", "tg=false"], "learning", each=True)
    out = tmp_path_factory.mktemp("learning") / "sw"
    return grid, out, sweep.learning(grid, seeds=2, opts=Options(out, progress=False))


def test_learning_grid_equals_runs_one_at_a_time(learning_sweep, tmp_path):
    """The three settings x 2 seeds in one graph; each setting's rows equal a learning run of that
    setting alone with the same keys, exactly. Equal by construction, as in the planner test: the
    reference is the same compiled computation (the group's padded config, the grid's batch width 6)
    with every lane given that setting's knobs, so only argument data differs from the sweep.
    (That padding n = 1 to 3 loss steps trains as n = 1 does is checked on the loss itself, above.)"""
    grid, out, res = learning_sweep
    base = grid.base
    assert [grid.name(i) for i in range(3)] == ["base", "n=1", "tg=False"]
    rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    (static, _), = sweep.groups(grid)
    keys = jnp.tile(runner.seed_keys(0, 2), (3, 1))
    labels = [{"seed": b % 2, "copy": b // 2} for b in range(6)]
    for i, setting in enumerate(grid.settings):
        knobs = jax.tree.map(lambda x: jnp.broadcast_to(x, (6,) + x.shape), loop.knobs(setting))
        ref = runner.learn(runner.LearnJob(static, keys, knobs, labels), Options(tmp_path / f"one{i}", progress=False)).rows
        ref = [r for r in ref if r["copy"] == i]  # the lanes the sweep gave setting i
        mine = [r for r in rows if r["setting"] == i]
        assert len(mine) == len(ref) == 2 * base.loop.total_episodes
        for a, b in zip(mine, ref):
            assert (a["seed"], a["episode"]) == (b["seed"], b["episode"])
            for k in ("return", "tracking_error", "smoothness", "env_steps"):
                assert a[k] == b[k], (i, k, a, b)
    for name in ("learning_curves.png", "fig6b_open_loop.png", "fig6d_swing.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert set(res["fig6b"]) == {"1", "3"}
    assert "| loss steps n |" in (out / "table.md").read_text()


def test_sharded_learning_phases_equal_unsharded(learning_sweep, tmp_path):
    """The learning sweep's 6 runs padded to 8 on 4 forced host devices: its exploration episodes
    and first trained models equal the 1-device sweep's. Two programs (2 robots a device vs 6), so
    compared before the closed loop and to a measured spread: exploration at batch widths 1, 2 and 6
    differed by at most 2.4e-6 in an observation and 1.3e-6 relative in a row's metric, the same
    under XLA's default, AVX2 and SSE4_2 instruction sets; the tolerances below are 4x and 80x
    that. (Later phases are closed-loop MPC, which amplifies last-bit differences: see sweep.py.)"""
    grid, out1, _ = learning_sweep
    out4 = tmp_path / "sw4"
    r = spawn([["sweep", "--kind", "learning", "--preset", "smoke", *LEARNING_GRID, "--seeds", "2",
                "--no-progress", "--out", str(out4)]], devices=4, stop_after=2)
    assert r.returncode == 3, r.stderr[-2000:]  # stopped after explore + train
    rows4 = [json.loads(l) for l in (out4 / "runs" / "group0" / "metrics.jsonl").read_text().splitlines()]
    rows1 = [json.loads(l) for l in (out1 / "runs" / "group0" / "metrics.jsonl").read_text().splitlines()]
    rows1 = rows1[: len(rows4)]
    assert len(rows4) == 6 and [r["kind"] for r in rows4] == ["explore"] * 6
    for a, b in zip(rows4, rows1):
        assert (a["setting"], a["seed"]) == (b["setting"], b["seed"])
        for k in ("return", "tracking_error", "smoothness"):
            np.testing.assert_allclose(a[k], b[k], rtol=1e-4, atol=1e-6)
    from mjx_mbrl.io import checkpoint

    template = runner.Runner(grid.base, 6).template()
    s4 = checkpoint.restore(out4 / "runs" / "group0" / "checkpoints", template, 2)
    s1 = checkpoint.restore(out1 / "runs" / "group0" / "checkpoints", template, 2)
    np.testing.assert_array_equal(np.asarray(s4.knobs.multi_step), [3, 3, 1, 1, 3, 3])
    np.testing.assert_allclose(np.asarray(s4.buffer.obs), np.asarray(s1.buffer.obs), rtol=1e-4, atol=1e-5)
    for a, b in zip(jax.tree.leaves(s4.train.best.norm), jax.tree.leaves(s1.train.best.norm)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)
    # Adam turns last-bit gradient differences of near-zero components into update differences of
    # up to the learning rate, and the best epoch can flip between near-equal validation losses, so
    # compare what the models predict on the run's own data (normalised deltas): the sharded and
    # unsharded models must agree at least 10 times better than two seeds' models do
    model = network.build(grid.base)

    def predictions(state, b, b_model):
        h, a, _, valid = B.transitions(jax.tree.map(lambda x: x[b], state.buffer), 4, jnp.ones(4, bool))
        mp = jax.tree.map(lambda x: x[b_model], state.train.best)
        return np.asarray(jax.vmap(lambda hh, aa: model.delta_normalized(mp, hh, aa))(h, a))[np.asarray(valid)]
    for b in range(6):
        diff = np.abs(predictions(s4, b, b) - predictions(s1, b, b)).mean()
        seeds_apart = np.abs(predictions(s1, b, b) - predictions(s1, b, b ^ 1)).mean()  # b ^ 1: the other seed
        assert diff < 0.1 * seeds_apart, (b, diff, seeds_apart)


def test_planner_sweep_resumes_on_4_devices(smoke_run, tmp_path):
    """3 settings x 2 seeds (6 runs padded to 8) on 4 forced host devices, killed after its first
    episode batch and resumed: equals the uninterrupted sweep."""
    out_run, _ = smoke_run
    args = ["sweep", "--kind", "planner", "--checkpoint", str(out_run), "--grid", "gamma=0.1,0.5,0.9",
            "--seeds", "2", "--episodes", "2", "--no-progress"]
    r = spawn([args + ["--out", str(tmp_path / "a")]], devices=4, stop_after=1)
    assert r.returncode == 3, r.stderr[-2000:]
    _, _, meta = C.load_meta(tmp_path / "a" / "checkpoints")
    assert meta.kind == "planner-sweep" and meta.done == 1 and len(meta.rows) == 6
    # in one process: the same --out without --resume is refused, then resumed; then uninterrupted
    r = spawn([args + ["--out", str(tmp_path / "a")], args + ["--out", str(tmp_path / "a"), "--resume"],
               args + ["--out", str(tmp_path / "b")]], devices=4)
    assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1]) == [2, 0, 0], r.stderr[-2000:]
    assert "pass --resume" in r.stderr
    assert _read_csv(tmp_path / "a" / "results.csv") == _read_csv(tmp_path / "b" / "results.csv")


def test_grid_errors_are_one_line(capsys):
    base = Config.smoke().validate()
    cases = [(["speed=1,2"], "planner", "not sweepable"), (["n=1,3"], "planner", "--kind learning"),
             (["gamma=1.5"], "learning", "cem.gamma must lie in [0, 1)"), (["horizon=x"], "learning", "cannot read"),
             (["gamma"], "learning", "FIELD=V1,V2"), (["gamma=0.1", "gamma=0.2"], "learning", "given twice"),
             (["mode=fast"], "learning", "unknown 'fast'")]
    for specs, kind, msg in cases:
        with pytest.raises(ConfigError, match=msg.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
            sweep.parse_grid(base, specs, kind)
    assert cli.main(["sweep", "--kind", "learning", "--preset", "smoke", "--grid", "wobble=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "sweepable" in err
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = capsys.readouterr().out
    for alias, field in sweep.ALIASES.items():
        assert f"{alias} = {field}" in text


def test_a_grid_over_the_rough_simulator_is_one_padded_group_with_its_own_knobs():
    """obs_delay 0 and 2 x motor model off/on: one static config (delay buffer 2, rough path on),
    each setting's own values as knobs. (That group runs: tests/test_host.py sweeps every planner
    field, obs_delay and motor_model among them, in one padded group.)"""
    grid = sweep.parse_grid(Config.smoke().validate(), ["obs_delay=0,2", "motor_model=false,true"], "planner")
    (static, idx), = sweep.groups(grid)
    assert static.sim.obs_delay == 2 and static.sim.enabled and idx == [0, 1, 2, 3]
    knobs = [loop.knobs(grid.settings[i]).sim for i in idx]
    assert [int(k.delay) for k in knobs] == [0, 0, 2, 2] and [bool(k.motor_model) for k in knobs] == [False, True] * 2
    (plain, _), = sweep.groups(sweep.parse_grid(Config.smoke().validate(), ["gamma=0.2,0.5"], "planner"))
    assert not plain.sim.enabled
