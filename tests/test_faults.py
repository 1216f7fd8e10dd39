"""Fault injection on what `train` writes: kill -9 mid-phase and mid-save, a full disk, truncated
files, flipped bytes, a second writer. Each ends in results identical to the uninterrupted run
(metrics and every checkpoint's checksums) or in a one-line refusal with nothing lost."""

import errno
import gc
import json
import os
import shutil
import signal

import jax
import numpy as np
import pytest
import damage
from cli_driver import inject, spawn

from mjx_mbrl.io import checkpoint as C
from mjx_mbrl.cli import main as cli
from mjx_mbrl.io import results
from mjx_mbrl.run import runner

pytestmark = pytest.mark.equality  # every test here compares runs (see conftest --isa)

ARGS = ["train", "--preset", "smoke", "--seeds", "2", "--no-video", "--no-progress"]


def _rows(out):
    return [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]


def _same_as(out, ref):
    """Every checkpoint step of `out` holds what `ref`'s does (their checksums are equal)."""
    assert C.steps(out / "checkpoints") == C.steps(ref / "checkpoints")
    for s in C.steps(ref / "checkpoints"):
        assert C.checksums(out / "checkpoints", s) == C.checksums(ref / "checkpoints", s), s
    assert _rows(out) == _rows(ref)


def _one_line(err: str) -> str:
    """The one message line of a refusal or failure (a resume's progress line aside)."""
    lines = [l for l in err.strip().splitlines() if not l.startswith("resuming after")]
    assert len(lines) == 1 and "Traceback" not in err and "Exception ignored" not in err, err
    return lines[0]


def _enospc(path):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))




def test_kill_mid_phase_and_mid_save_then_resume_is_identical(smoke_run, tmp_path, capsys):
    """SIGKILL while phase 3 (collect) is being saved (episodes simulated, no checkpoint yet), then,
    resumed, while step 3 is committed (its files written, the step not complete): the next resume
    ends with the uninterrupted run's metrics and checkpoints, bit for bit. The killed processes'
    lock file stays behind; their lock died with them, so the resume takes the folder over. Equal by
    construction: every process compiles the same phases from the same config and batch width, and
    a resumed phase starts from the checkpoint's exact state."""
    ref = smoke_run[0]
    out = tmp_path / "killed"
    args = ARGS + ["--out", str(out)]
    r = spawn([args], kill_at="rollout:2")
    assert r.returncode == -signal.SIGKILL, r.stderr
    # phase 2's checkpoint is written in the background while phase 3 runs: complete or not yet
    done = C.steps(out / "checkpoints")
    assert done in ([1], [1, 2]) and _rows(out) == _rows(ref)[:2]  # phase 1's rows (phase 2 has none)
    assert (out / ".lock").exists()
    assert cli.main(args) == 2 and "--resume" in _one_line(capsys.readouterr().err)
    r = spawn([args + ["--resume"]], kill_at="commit:1")
    assert r.returncode == -signal.SIGKILL and f"resuming after phase {len(done)}/4" in r.stderr, r.stderr
    assert C.steps(out / "checkpoints") == done
    assert cli.main(args + ["--resume"]) == 0
    assert f"resuming after phase {len(done)}/4" in capsys.readouterr().err
    _same_as(out, ref)
    with np.load(out / "rollout_latest.npz") as got, np.load(ref / "rollout_latest.npz") as want:
        assert all(np.array_equal(got[k], want[k]) for k in want.files)  # the last collect phase's


def test_a_full_disk_fails_in_one_line_and_loses_nothing(smoke_run, tmp_path, capsys):
    """No space left while step 3 is committed, then while metrics.jsonl is replaced: one line and
    exit 1 each time, the steps before and the old metrics intact; the resume after is identical."""
    ref = smoke_run[0]
    out = tmp_path / "full"
    shutil.copytree(ref / "checkpoints", out / "checkpoints")
    for s in (3, 4):
        shutil.rmtree(out / "checkpoints" / str(s))
    args = ARGS + ["--out", str(out), "--resume"]
    with inject("commit", 1, _enospc):
        assert cli.main(args) == 1
    assert "No space left on device" in _one_line(capsys.readouterr().err)
    assert C.steps(out / "checkpoints") == [1, 2] and _rows(out) == _rows(ref)[:2]
    with inject("write", 2, _enospc):  # 1: the resume's rewrite of metrics.jsonl; 2: after step 3
        assert cli.main(args) == 1
    capsys.readouterr()
    assert C.steps(out / "checkpoints") == [1, 2, 3] and _rows(out) == _rows(ref)[:2]
    assert cli.main(args) == 0
    _same_as(out, ref)


def test_damaged_steps_are_reported_and_skipped(smoke_run, tmp_path, capfd):
    """Step 4 truncated, step 3 with 64 flipped bytes (same size): the loader says so in one line and
    uses step 2 (the same arrays as the intact copy's); --resume sets 3 and 4 aside and ends
    identical to the uninterrupted run."""
    ref = smoke_run[0]
    out = tmp_path / "damaged"
    shutil.copytree(ref / "checkpoints", out / "checkpoints")
    damage.truncate(out / "checkpoints" / "4")
    f = damage.largest(out / "checkpoints" / "3")
    data = bytearray(f.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = bytes(b ^ 0xFF for b in data[len(data) // 2: len(data) // 2 + 64])
    f.write_bytes(bytes(data))

    cfg, rs, _ = runner.load_run(out)
    gc.collect()  # the truncated step's abandoned reads: freed quietly
    line = _one_line(capfd.readouterr().err)  # at the file descriptor: TensorStore's threads write there
    assert "step 4 is" in line and "and 1 newer damaged steps" in line and "using step 2" in line, line
    intact = C.restore(ref / "checkpoints", runner.Runner(cfg, 2).template(), 2)
    for x, y in zip(jax.tree.leaves(rs), jax.tree.leaves(intact)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # where the flipped bytes land in TensorStore's file (its layout varies from run to run) decides
    # whether decoding fails or the values come back wrong and fail their checksum: both are Damaged
    # (the checksum path alone, deterministically: the slice test below)
    with pytest.raises(C.Damaged, match="step 3 is (damaged: .* does not match its checksum|incomplete or corrupt)"):
        C.restore(out / "checkpoints", runner.Runner(cfg, 2).template(), 3)

    assert cli.main(ARGS + ["--out", str(out), "--resume"]) == 0
    assert "using step 2" in capfd.readouterr().err
    assert sorted(p.name for p in (out / "checkpoints-damaged").iterdir()) == ["3", "4"]
    _same_as(out, ref)


def test_a_damaged_episode_slice_fails_the_steps_that_name_it_and_is_written_again(smoke_run, tmp_path, capfd):
    """The buffer is stored one episode slice per file, shared by the steps: flipped bytes in a slice
    that steps 3 and 4 name (an episode of the collect phase) fail both; the loader says so in one
    line and uses step 2; the bad file goes to checkpoints-damaged/slices/, and --resume writes it
    again and ends identical to the uninterrupted run."""
    ref = smoke_run[0]
    out = tmp_path / "slice"
    shutil.copytree(ref / "checkpoints", out / "checkpoints")
    named = lambda s: set(C.checksums(out / "checkpoints", s)["slices"]["buffer.obs"]["slices"])
    new = sorted(named(3) - named(2))
    assert new and named(4) >= set(new)
    f = out / "checkpoints" / C.SLICES / f"{new[0]}.npy"
    data = bytearray(f.read_bytes())
    data[-64:] = bytes(b ^ 0xFF for b in data[-64:])
    f.write_bytes(bytes(data))

    runner.load_run(out)
    line = _one_line(capfd.readouterr().err)
    assert "step 4 is damaged: buffer.obs" in line and "using step 2" in line, line
    assert (out / "checkpoints-damaged" / C.SLICES / f.name).exists() and not f.exists()
    assert cli.main(ARGS + ["--out", str(out), "--resume"]) == 0
    assert "using step 2" in capfd.readouterr().err
    assert f.read_bytes() == (ref / "checkpoints" / C.SLICES / f.name).read_bytes()
    _same_as(out, ref)


def test_damaged_meta_is_found_and_no_intact_step_is_one_line(smoke_run, tmp_path):
    """A changed value in a step's JSON (still valid JSON) fails its checksum, and the config comes
    from the newest intact step; with every step damaged, loading is refused in one line."""
    ref = smoke_run[0]
    out = tmp_path / "meta"
    shutil.copytree(ref / "checkpoints", out / "checkpoints")
    for s in (4, 3, 2, 1):
        f = next(p for p in (out / "checkpoints" / str(s) / "meta").iterdir() if "commit" not in p.name)
        f.write_text(f.read_text().replace('"episode": 0', '"episode": 7', 1))
        with pytest.raises(C.Damaged, match="metadata does not match its checksum"):
            C.load_meta(out / "checkpoints", s)
        if s > 1:
            assert C.load_meta(out / "checkpoints")[0] == s - 1
    with pytest.raises(C.CheckpointError) as e:
        runner.load_run(out)
    assert "\n" not in str(e.value) and "no intact checkpoint" in str(e.value)


def test_a_second_writer_to_a_run_folder_is_refused(tmp_path, capsys):
    """While a run holds its folder (here: this test, through a second open file, which flock treats
    as another owner), `train` into it is refused in one line and writes nothing there."""
    out = tmp_path / "o"
    with results.exclusive(out):
        assert cli.main(ARGS + ["--out", str(out)]) == 2
        assert "being written by another run" in _one_line(capsys.readouterr().err)
    assert [p.name for p in out.iterdir()] == [".lock"]


def _files(folder):
    """Every file's bytes but the lock's (whose text names the last process that held the folder)."""
    return {str(f.relative_to(folder)): f.read_bytes() for f in sorted(folder.rglob("*"))
            if f.is_file() and f.name != ".lock"}


def test_zero_shot_into_another_run_is_refused_before_computing(smoke_run, tmp_path, capsys):
    """zero-shot --out a train run's folder, a finished zero-shot's, or one that another run holds:
    refused in one line before anything is computed (a source that would compute fails the test),
    the train run left byte for byte as it was."""
    from mjx_mbrl.run import zeroshot

    def source(*args):
        raise AssertionError("computed before the folder was claimed")

    run = tmp_path / "run"
    shutil.copytree(smoke_run[0], run)
    before = _files(run)
    assert cli.main(["zero-shot", "--checkpoint", str(run), "--task", "backward", "--out", str(run), "--no-video"]) == 2
    assert "holds a model checkpoint" in _one_line(capsys.readouterr().err)
    with pytest.raises(C.CheckpointError, match="holds a model checkpoint"):
        zeroshot.zero_shot(run, "backward", 1, 1, run, video=False, source=source)
    assert _files(run) == before
    done = tmp_path / "done"  # what a finished zero-shot leaves
    done.mkdir()
    (done / "metrics.jsonl").write_text('{"seed": 0, "task": "backward"}\n')
    (done / "summary.json").write_text('{"task": "backward"}')
    with pytest.raises(C.CheckpointError, match="already holds a zero-shot run"):
        zeroshot.zero_shot(run, "forward", 1, 1, done, video=False, source=source)
    with results.exclusive(tmp_path / "busy"):
        with pytest.raises(C.CheckpointError, match="being written by another run"):
            zeroshot.zero_shot(run, "forward", 1, 1, tmp_path / "busy", video=False, source=source)


def test_a_learning_sweep_into_a_train_run_is_refused_before_training(smoke_run, tmp_path, capsys, monkeypatch):
    """sweep --kind learning --out a train run's folder (whose metrics.jsonl it would replace):
    refused in one line before any group trains."""
    from mjx_mbrl.run import runner as R

    monkeypatch.setattr(R, "learn", lambda *a: (_ for _ in ()).throw(AssertionError("trained into a train run")))
    run = tmp_path / "run"
    shutil.copytree(smoke_run[0], run)
    before = _files(run)
    assert cli.main(["sweep", "--kind", "learning", "--preset", "smoke", "--grid", "gamma=0.1,0.2", "--seeds", "1",
                     "--no-progress", "--out", str(run)]) == 2
    assert "holds a model checkpoint" in _one_line(capsys.readouterr().err)
    assert _files(run) == before
