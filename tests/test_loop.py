"""The learning loop at smoke sizes: files and keys, kill-and-resume equality."""

import json

import numpy as np
from cli_driver import spawn

from mjx_mbrl import cli, loop
from mjx_mbrl.config import Config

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


def test_kill_and_resume_equals_uninterrupted(smoke_run, tmp_path, capsys):
    """Killed (in another process, abruptly) right after the first training phase's checkpoint,
    then resumed here: the same metrics, bit for bit, as the uninterrupted run."""
    out_ref, rows_ref = smoke_run
    out = tmp_path / "killed"
    args = ["train", "--preset", "smoke", "--seeds", "2", "--out", str(out), "--no-video", "--no-progress"]
    r = spawn([args], stop_after=2)
    assert r.returncode == 3, r.stderr
    partial = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert partial == rows_ref[:2]  # the exploration episodes of both seeds
    assert cli.main(args) == 2 and "--resume" in capsys.readouterr().err  # refuses to overwrite a run
    assert cli.main(args + ["--resume"]) == 0
    assert "resuming after phase 2/4" in capsys.readouterr().err
    resumed = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert resumed == rows_ref  # bit-identical metrics on the same device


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


def test_a_second_writer_to_a_run_folder_is_refused(tmp_path, capsys):
    """While a run holds its folder (here: this test, through a second open file, which flock treats
    as another owner), `train` into it is refused in one line and writes nothing there."""
    from mjx_mbrl import results

    out = tmp_path / "o"
    with results.exclusive(out):
        assert cli.main(["train", "--preset", "smoke", "--out", str(out), "--no-video", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "being written by another run" in err[0], err
    assert [p.name for p in out.iterdir()] == [".lock"]
