"""The learning loop at smoke sizes: files and keys, kill-and-resume equality."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from mjx_mbrl import loop, runner
from mjx_mbrl.config import Config

ROOT = Path(__file__).resolve().parent.parent
KEYS = {"seed", "episode", "env_steps", "return", "mean_speed", "tracking_error", "fell"}


def _cli(*args, stop_after=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               JAX_COMPILATION_CACHE_DIR=str(ROOT / ".cache" / "jax"))
    if stop_after:
        env[runner.STOP_AFTER_ENV] = str(stop_after)
    return subprocess.run([sys.executable, "-m", "mjx_mbrl.cli", *args], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=900)


def test_smoke_run_writes_every_file(smoke_run):
    out, rows = smoke_run
    cfg = Config.smoke()
    lines = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert lines == rows
    assert len(lines) == 2 * cfg.loop.total_episodes
    for r in lines:
        assert KEYS <= set(r)
    # env_steps counts the valid transitions collected so far, per seed
    for s in (0, 1):
        mine = [r for r in lines if r["seed"] == s]
        np.testing.assert_array_equal([r["env_steps"] for r in mine], np.cumsum([r["length"] for r in mine]))
        assert [r["episode"] for r in mine] == list(range(cfg.loop.total_episodes))
        assert [r["kind"] for r in mine] == ["explore"] + ["collect"] * 3
    for name in ("learning_curve.png", "speed_tracking.png", "gait.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert (out / "last_episode.mp4").stat().st_size > 1000
    assert (out / "checkpoints").is_dir()
    assert len(loop.phases(cfg)) == 4


def test_kill_and_resume_equals_uninterrupted(smoke_run, tmp_path):
    out_ref, rows_ref = smoke_run
    out = tmp_path / "killed"
    args = ["train", "--preset", "smoke", "--seeds", "2", "--out", str(out), "--no-video", "--no-progress"]
    r = _cli(*args, stop_after=2)  # dies right after the first training phase's checkpoint
    assert r.returncode == 3, r.stderr
    partial = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert partial == rows_ref[:2]  # the exploration episodes of both seeds
    r = _cli(*args)
    assert r.returncode == 2 and "--resume" in r.stderr  # refuses to overwrite a run
    r = _cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    assert "resuming after phase 2/4" in r.stderr
    resumed = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert resumed == rows_ref  # bit-identical metrics on the same device
