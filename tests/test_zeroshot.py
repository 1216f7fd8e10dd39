"""Zero-shot tasks from a checkpoint touch neither the buffer nor the model; render writes MP4s."""

import hashlib
import json

import imageio_ffmpeg
import jax
import numpy as np
import pytest
import damage

from mjx_mbrl.run import runner, zeroshot
from mjx_mbrl.io.checkpoint import CheckpointError


def _digest(folder):
    h = hashlib.sha256()
    for f in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(str(f.relative_to(folder)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def zero_shot_run(smoke_run, tmp_path_factory):
    """Zero-shot turn_left through a copy of the smoke run whose newest step (4) is truncated: it
    plans with step 3's models, says so, and leaves the damaged step where it is."""
    out_run = damage.copy_with_newest_truncated(smoke_run[0], tmp_path_factory.mktemp("zs") / "run")
    _, before, _ = runner.load_run(out_run)
    digest = _digest(out_run / "checkpoints")
    out = tmp_path_factory.mktemp("zs") / "turn"
    # a yaw-rate window longer than the model's history: the robot's and the planner's states
    # keep 11 observations, the model sees the newest 4
    summary = zeroshot.zero_shot(out_run, "turn_left", episodes=2, seeds=3, out=out,
                                 overrides=["task.yaw_rate_window=10"])
    return out_run, before, digest, out, summary


def test_zero_shot_leaves_buffer_and_model_untouched(zero_shot_run):
    out_run, before, digest, _, _ = zero_shot_run
    assert _digest(out_run / "checkpoints") == digest  # nothing written to the checkpoint
    _, after, _ = runner.load_run(out_run)
    for a, b in zip(jax.tree.leaves((before.buffer, before.train)), jax.tree.leaves((after.buffer, after.train))):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_zero_shot_writes_its_files(zero_shot_run):
    _, _, _, out, summary = zero_shot_run
    rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 3 * 2 and {r["task"] for r in rows} == {"turn_left"}
    assert [r["model_seed"] for r in rows] == [0, 0, 1, 1, 0, 0]  # 3 eval seeds over 2 trained models
    assert summary["desired_yaw_rate"] == 15.0 and summary["episodes"] == 2
    assert summary["source"] == "the trained model of checkpoint step 3/4"  # step 4 is damaged
    for name in ("speed_tracking.png", "xy.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert (out / "zero_shot.mp4").stat().st_size > 1000
    data = np.load(out / "rollout_latest.npz")
    assert data["qpos"].shape[:2] == (3, 2)


def test_render_side_by_side_at_real_time(zero_shot_run, tmp_path):
    _, _, _, out, _ = zero_shot_run
    from mjx_mbrl.io.render import render_saved

    mp4 = tmp_path / "pair.mp4"
    n = render_saved(out / "rollout_latest.npz", mp4, seed=1, episode=0, compare=out / "rollout_latest.npz")
    reader = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(reader)
    assert meta["size"][0] == 2 * 640  # two 640-wide views side by side
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames == n and abs(secs - 0.6) < 0.05  # the smoke episode's 0.6 s at real-time speed
    # --compare-seed picks another run of the compared file
    import numpy as np

    from mjx_mbrl.io.render import saved_episode

    data = np.load(out / "rollout_latest.npz")
    np.testing.assert_array_equal(saved_episode(out / "rollout_latest.npz", 2, 0),
                                  data["qpos"][2, 0, : int(data["length"][2, 0]) + 1])
    assert render_saved(out / "rollout_latest.npz", tmp_path / "b.mp4", seed=1, episode=0,
                        compare=out / "rollout_latest.npz", compare_seed=2) == n
    with pytest.raises(ValueError, match="no seed 9"):
        render_saved(out / "rollout_latest.npz", tmp_path / "x.mp4", compare=out / "rollout_latest.npz", compare_seed=9)
    with pytest.raises(ValueError, match="no seed 7"):
        render_saved(out / "rollout_latest.npz", tmp_path / "x.mp4", seed=7)


def test_zero_shot_refuses_bad_checkpoint_and_task(smoke_run, tmp_path):
    from mjx_mbrl.core.config import ConfigError

    with pytest.raises(CheckpointError):
        zeroshot.zero_shot(tmp_path / "nothing", "backward", 1, 1, tmp_path / "o")
    with pytest.raises(ConfigError, match="known"):
        zeroshot.zero_shot(smoke_run[0], "moonwalk", 1, 1, tmp_path / "o")
