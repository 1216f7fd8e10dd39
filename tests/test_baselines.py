"""Brax PPO and SAC on the smoke preset: the JAX compatibility shim, the files a run writes, the
policy checkpoint round trip, resume, zero-shot and render with a policy, one-line refusals."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import damage

from mjx_mbrl.baselines import brax_train as baselines
from mjx_mbrl.baselines.config import learners
from mjx_mbrl.cli import main as cli
from mjx_mbrl.core.config import Config
from mjx_mbrl.run.host import Options

STEPS = {"ppo": 2000, "sac": 400}


def hp(algo):
    """The smoke preset's learner section of `algo`."""
    return learners("smoke").of(algo)


def test_device_put_replicated_shim():
    tree = {"a": jnp.arange(6.0).reshape(2, 3), "b": jnp.int32(7)}
    devices = jax.local_devices()
    out = baselines.device_put_replicated(tree, devices)
    assert out["a"].shape == (len(devices), 2, 3) and out["b"].shape == (len(devices),)
    for i in range(len(devices)):
        np.testing.assert_array_equal(np.asarray(out["a"][i]), np.asarray(tree["a"]))
    assert out["a"].sharding.device_set == set(devices)
    baselines.brax_compat()
    assert hasattr(jax, "device_put_replicated")


@pytest.fixture(scope="module", params=["ppo", "sac"])
def trained(request, tmp_path_factory):
    algo = request.param
    out = tmp_path_factory.mktemp(algo) / "run"
    cfg = Config.smoke().validate()
    summary = baselines.run(cfg, hp(algo), STEPS[algo], 1, Options(out, progress=False))
    return algo, cfg, out, summary


def test_run_writes_curve_metrics_and_video(trained):
    algo, cfg, out, summary = trained
    rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    steps = [r["env_steps"] for r in rows]
    assert len(rows) == hp(algo).num_evals
    assert steps[0] == 0 and steps == sorted(steps) and steps[-1] >= STEPS[algo]
    assert all(r["algo"] == algo and r["fall_rate"] == 0.0 and r["episode_length"] == cfg.episode_steps
               for r in rows)
    assert (out / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "final_policy.mp4").stat().st_size > 1000
    assert summary["final"]["falls"] == 0 and summary["env_steps"] == steps[-1]


def test_policy_checkpoint_round_trip(trained):
    """The restored policy replays the run's final evaluation episodes exactly."""
    algo, cfg, out, _ = trained
    cfg2, hp2, stacked, meta = baselines.load_policy(out)
    assert hp2 == hp(algo) and meta.done == 1 and cfg2 == cfg
    saved = np.load(out / "rollout_latest.npz")
    keys = jax.vmap(lambda s: jax.random.split(jax.random.fold_in(jax.random.PRNGKey(0), 55_555 + s), 4))(
        jnp.arange(1))
    eps = baselines.evaluate(hp(algo), baselines.make_env(cfg), stacked, keys)
    np.testing.assert_array_equal(np.asarray(eps.obs), saved["obs"])
    np.testing.assert_array_equal(np.asarray(eps.actions), saved["actions"])


@pytest.mark.equality
def test_resume_adds_seeds_and_keeps_the_first(trained, tmp_path):
    algo, cfg, out, _ = trained
    if algo != "ppo":
        pytest.skip("one trainer suffices for the host loop")
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    before = (out / "metrics.jsonl").read_text().splitlines()
    with pytest.raises(Exception, match="--resume"):
        baselines.run(cfg, hp(algo), STEPS[algo], 2, Options(copy, progress=False, video=False))
    baselines.run(cfg, hp(algo), STEPS[algo], 2, Options(copy, resume=True, progress=False, video=False))
    after = (copy / "metrics.jsonl").read_text().splitlines()
    assert after[: len(before)] == before and {json.loads(l)["seed"] for l in after} == {0, 1}
    _, _, stacked, meta = baselines.load_policy(copy)
    assert meta.done == 2
    first = baselines.load_policy(out)[2]
    for a, b in zip(jax.tree.leaves(first), jax.tree.leaves(stacked)):
        np.testing.assert_array_equal(np.asarray(a)[0], np.asarray(b)[0])
    with pytest.raises(Exception, match="other arguments"):
        baselines.run(cfg, hp(algo), STEPS[algo] * 2, 2, Options(copy, resume=True, progress=False, video=False))
    # its newest step (the second seed's) damaged: the loader falls back to step 1, the first policy
    damaged = damage.copy_with_newest_truncated(copy, tmp_path / "damaged")
    _, _, stacked, meta = baselines.load_policy(damaged)
    assert meta.done == 1
    for a, b in zip(jax.tree.leaves(first), jax.tree.leaves(stacked)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_zero_shot_and_render_take_a_policy(trained, tmp_path, capsys):
    algo, cfg, out, _ = trained
    if algo != "sac":
        pytest.skip("one trainer suffices")
    from mjx_mbrl.run.zeroshot import zero_shot

    runs = {t: zero_shot(out, t, episodes=1, seeds=2, out=tmp_path / t, video=False, source=baselines.policy_source)
            for t in ("backward", "forward")}
    saved = {t: np.load(tmp_path / t / "rollout_latest.npz") for t in runs}
    # a policy cannot be re-targeted (its input holds no task): on backward it does what it does on
    # forward, step for step, and the rows score that on backward's reward (paper Eq. 5 with v_des
    # ramping to -0.3 m/s, written out here in float64)
    np.testing.assert_array_equal(saved["backward"]["actions"], saved["forward"]["actions"])
    rows = [json.loads(l) for l in (tmp_path / "backward" / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and {r["task"] for r in rows} == {"backward"} and runs["backward"]["seeds"] == 2
    dt, task = cfg.robot.control_dt, cfg.task
    for s, r in enumerate(rows):
        obs, n = np.asarray(saved["backward"]["true_obs"][s, 0], np.float64), int(saved["backward"]["length"][s, 0])
        t = dt * np.arange(1, n + 1)
        v_des = task.backward_speed * np.minimum(t / task.ramp_time, 1.0)
        o = obs[1:n + 1]
        reward = -np.abs(o[:, 0] - v_des) - 0.001 * np.abs(o[:, 5]) - 0.01 * (o[:, 3] ** 2 + o[:, 4] ** 2)
        assert r["return"] == pytest.approx(reward.sum() * dt, rel=1e-4, abs=1e-5)
    assert cli.main(["render", str(out), "--out", str(tmp_path / "p.mp4")]) == 0
    import imageio_ffmpeg

    frames = json.loads(capsys.readouterr().out)["frames"]
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "p.mp4"))
    assert n == frames and abs(secs - cfg.task.episode_time) < 0.05  # one whole episode at real-time speed


def _one_line_refusal(capsys, argv, *, match, out=None):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    if out is not None:
        assert not out.exists()


def test_bad_input_is_refused_in_one_line(trained, tmp_path, capsys):
    algo, cfg, out, _ = trained
    if algo != "ppo":
        pytest.skip("one trainer suffices")
    from mjx_mbrl.io import checkpoint

    model_run = tmp_path / "model_run"  # what `train` writes, minus the arrays: its meta has no policy
    checkpoint.save(model_run / "checkpoints", 1, {"x": jnp.zeros(1)}, cfg, checkpoint.RunMeta("model", 1, runs=1))
    o = tmp_path / "o"
    _one_line_refusal(capsys, ["baseline", "--algo", "dqn", "--steps", "5000", "--out", str(o)], match="--algo", out=o)
    _one_line_refusal(capsys, ["baseline", "--algo", "ppo", "--steps", "39", "--preset", "smoke", "--out", str(o)],
                      match="below one PPO training batch (40", out=o)
    _one_line_refusal(capsys, ["baseline", "--algo", "sac", "--steps", "19", "--preset", "smoke", "--out", str(o)],
                      match="below one SAC training batch (20", out=o)
    # a policy where a model is expected, and the reverse
    _one_line_refusal(capsys, ["sweep", "--kind", "planner", "--checkpoint", str(out), "--grid", "gamma=0.1,0.2",
                               "--out", str(o)], match="is a policy checkpoint", out=o)
    _one_line_refusal(capsys, ["render", str(model_run), "--out", str(o)], match="no such rollout file", out=o)
    _one_line_refusal(capsys, ["baseline", "--algo", "ppo", "--steps", "40", "--preset", "smoke", "--resume",
                               "--out", str(model_run)], match="is a model checkpoint")
