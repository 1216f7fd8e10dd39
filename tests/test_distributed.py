"""Runs past one process: a smoke training run and a smoke planner sweep started as 2
processes x 2 forced host devices under jax.distributed (CPU collectives through gloo) give the
results of 1 process x 4 devices exactly, and those of 1 process x 1 device (the shared smoke run)
where the batch layout cannot matter; a run resumed under both processes (from the first 2 phases of
the 1-process run's checkpoint: the restore, not the kill, is what multi-process adds to the fault
tests of tests/test_faults.py) ends as the uninterrupted one.

Why exact across 2 x 2 and 1 x 4: the 4 runs sit one per device in both, so every device runs
the same per-device program on the same inputs; the processes only exchange results. Against 1 x 1 (the runs vmapped on one device) XLA's kernels
see a batch of 2 instead of 1 and may round the last bit differently; closed-loop MPC amplifies
that from the first trained model on (see tests/test_sweep.py), so there only the exploration
episodes (open loop) are compared, to float tolerance."""

import csv
import json
import shutil

import numpy as np
import pytest
from cli_driver import spawn, spawn_processes

pytestmark = pytest.mark.equality  # every test here compares runs (see conftest --isa)

TRAIN = ["train", "--preset", "smoke", "--seeds", "4", "--no-video", "--no-progress"]


def _sweep(ck):
    return ["sweep", "--kind", "planner", "--checkpoint", str(ck), "--grid", "gamma=0.2,0.8", "--seeds", "2",
            "--episodes", "1", "--no-progress"]


def _rows(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same two commands (train, then a planner sweep of its checkpoint) as 1 process x 4
    devices, and as 2 processes x 2 devices resuming the train run from the first's steps 1-2."""
    d = tmp_path_factory.mktemp("dist")
    one = spawn([TRAIN + ["--out", str(d / "p1")], _sweep(d / "p1") + ["--out", str(d / "s1")]], devices=4)
    assert one.returncode == 0 and json.loads(one.stdout.splitlines()[-1]) == [0, 0], one.stderr[-3000:]
    shutil.copytree(d / "p1" / "checkpoints", d / "p2" / "checkpoints",
                    ignore=lambda folder, names: [n for n in names if n.isdigit() and int(n) > 2])
    resumed = spawn_processes([TRAIN + ["--out", str(d / "p2"), "--resume"], _sweep(d / "p2") + ["--out", str(d / "s2")]])
    for r in resumed:
        assert r.returncode == 0 and json.loads(r.stdout.splitlines()[-1]) == [0, 0], r.stderr[-3000:]
    return d, resumed


def test_two_processes_equal_one_process_of_four_devices(runs):
    """Equal by construction: both compile one program for a mesh of 4 devices with 1 run a device,
    so every device runs the same partitioned computation on the same inputs, whichever process
    holds it; a wrong shard, key or resumed state changes the rows."""
    d, resumed = runs
    assert "resuming after phase 2/" in resumed[0].stderr
    assert _rows(d / "p2" / "metrics.jsonl") == _rows(d / "p1" / "metrics.jsonl")  # every field, every row
    assert _csv(d / "s2" / "results.csv") == _csv(d / "s1" / "results.csv")
    assert (d / "p2" / ".lock").read_text().strip().isdigit()  # process 0 held the folder (its pid)
    printed = [line for line in resumed[0].stdout.splitlines() if line.startswith("{")]
    assert json.loads(printed[0])["episodes"] == 4 and json.loads(printed[1])["kind"] == "planner"
    assert not any(line.startswith("{") for line in resumed[1].stdout.splitlines())  # process 0 alone reports


def test_each_process_writes_its_shard_of_the_checkpoint(runs):
    from mjx_mbrl.io import checkpoint
    from mjx_mbrl.run import runner

    d, _ = runs
    step = checkpoint.latest_step(d / "p2" / "checkpoints")
    state = d / "p2" / "checkpoints" / str(step) / "state"
    assert {p.name for p in state.glob("ocdbt.process_*")} == {"ocdbt.process_0", "ocdbt.process_1"}
    # and it restores in one process of one device as the 4-device run's checkpoint does
    _, a, _ = runner.load_run(d / "p2")
    _, b, _ = runner.load_run(d / "p1")
    for x, y in zip(jax_leaves(a), jax_leaves(b)):
        np.testing.assert_array_equal(x, y)


def jax_leaves(tree):
    import jax

    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def test_exploration_equals_one_device_to_float_tolerance(runs, smoke_run):
    """Seeds 0 and 1 of the 2 x 2 run explore as the shared in-process smoke run's 2 seeds on one
    device (a run's keys do not depend on how many seeds it has: runner.seed_keys). Another batch
    width is another program: exploration (open loop, before any plan) at widths 1, 2 and 6
    differed by at most 1.3e-6 relative in these metrics under XLA's default, AVX2 and SSE4_2
    instruction sets; rtol 1e-4 is 80x that, and a wrong seed's keys miss it by far."""
    d, _ = runs
    rows1 = [r for r in smoke_run[1] if r["kind"] == "explore"]
    rows2 = [r for r in _rows(d / "p2" / "metrics.jsonl") if r["kind"] == "explore" and r["seed"] < 2]
    assert len(rows1) == len(rows2) == 2
    for a, b in zip(rows2, rows1):
        assert (a["seed"], a["episode"]) == (b["seed"], b["episode"])
        for k in ("return", "mean_speed", "tracking_error", "smoothness"):
            np.testing.assert_allclose(a[k], b[k], rtol=1e-4, atol=1e-6)


def test_bad_process_arguments_are_one_line(capsys, monkeypatch):
    from mjx_mbrl.cli import main as cli

    for var in ("MJX_MBRL_COORDINATOR", "MJX_MBRL_NUM_PROCESSES", "MJX_MBRL_PROCESS_ID", "MJX_MBRL_DISTRIBUTED"):
        monkeypatch.delenv(var, raising=False)
    cases = [(["--coordinator", "127.0.0.1:1"], "needs --num-processes"),
             (["--process-id", "1"], "coordinator's address"),
             (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"], "must lie in 0..1"),
             (["--distributed"], "no cluster launcher")]
    for extra, msg in cases:
        assert cli.main(["train", "--preset", "smoke", "--out", "/nonexistent/never", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and msg in err, err
