"""The learning loop at smoke sizes: files and keys; --resume refuses another run (kills, damage and
full disks: test_faults.py)."""

import json

import numpy as np

from mjx_mbrl.cli import main as cli
from mjx_mbrl.learn import loop
from mjx_mbrl.core.config import Config

KEYS = {"seed", "episode", "env_steps", "return", "mean_speed", "tracking_error", "fell"}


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


def test_resume_with_other_seed_or_config_is_refused_naming_it(smoke_run, capsys):
    """--resume continues only the run that is there: another --seed or a changed field is refused
    in one line (naming the field), and the run is left as it was."""
    out = smoke_run[0]
    before = (out / "metrics.jsonl").read_bytes()
    args = ["train", "--preset", "smoke", "--seeds", "2", "--out", str(out), "--no-video", "--no-progress", "--resume"]
    for extra, match in ((["--seed", "5"], "--seed"), (["--set", "cem.gamma=0.3"], "cem.gamma differ")):
        assert cli.main(args + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err
    assert (out / "metrics.jsonl").read_bytes() == before
