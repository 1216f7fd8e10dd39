"""The one host loop (run/host.py): TensorBoard scalars equal metrics.jsonl (read back with an
event-file reader written here from the TFRecord format, not tensorboardX's writer code), and a
planner sweep over every sweepable field of the table (fields.FIELDS) writes its table.md."""

import json
import struct
import time

import jax.numpy as jnp
import pytest
import damage

from mjx_mbrl.cli import main as cli
from mjx_mbrl.run import fields, host


def read_events(folder):
    """{tag: [(step, value)]} of every scalar in the event files under `folder` (TFRecord: a length,
    its CRC, the Event proto, its CRC; CRCs not checked)."""
    from tensorboardX.proto import event_pb2

    out = {}
    for f in sorted(folder.glob("events.out.tfevents.*")):
        data, i = f.read_bytes(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i: i + 8])
            ev = event_pb2.Event.FromString(data[i + 12: i + 12 + n])
            i += 12 + n + 4
            for v in ev.summary.value:
                out.setdefault(v.tag, []).append((ev.step, v.simple_value))
    return out


def test_tensorboard_scalars_equal_metrics_rows(smoke_run):
    """The shared smoke run writes with --tensorboard: one folder per seed, one tag per metric,
    each row's value at its env_steps."""
    out, rows = smoke_run
    runs = sorted(p.name for p in (out / "tensorboard").iterdir())
    assert runs == ["seed=0", "seed=1"]
    for s in (0, 1):
        ev = read_events(out / "tensorboard" / f"seed={s}")
        mine = [r for r in rows if r["seed"] == s]
        assert {"return", "mean_speed_const", "fell", "length", "episode"} <= set(ev)
        for tag in ("return", "mean_speed_const", "tracking_error", "fell", "episode"):
            assert [st for st, _ in ev[tag]] == [r["env_steps"] for r in mine]
            assert [v for _, v in ev[tag]] == pytest.approx([float(r[tag]) for r in mine], rel=1e-6, abs=1e-7)


def test_planner_sweep_over_every_sweepable_field_writes_its_table(smoke_run, tmp_path, capsys):
    """One value off the base for every field a planner sweep takes (--each: one padded group,
    one compile), 1 seed x 1 episode: its table.md has a table per field under the table's title;
    the learning-only fields are refused in one line naming --kind learning. The checkpoint's
    newest step is damaged: the sweep plans with the step before and says which."""
    planner_fields = [f for f in fields.FIELDS if not f.learning_only]
    other = {"gamma": "0.3", "horizon": "16", "iterations": "1", "mode": "sync", "obs_delay": "2",
             "motor_model": "true", "noise_vel": "0.02", "noise_rpy": "0.005", "noise_motor": "0.002"}
    assert set(other) == {f.alias for f in planner_fields}
    out = tmp_path / "sw"
    grid = sum((["--grid", f"{a}={v}"] for a, v in other.items()), [])
    damaged = damage.copy_with_newest_truncated(smoke_run[0], tmp_path / "run")
    assert cli.main(["sweep", "--kind", "planner", "--checkpoint", str(damaged), "--each", *grid,
                     "--seeds", "1", "--episodes", "1", "--out", str(out), "--no-progress"]) == 0
    captured = capsys.readouterr()
    printed = json.loads(captured.out.splitlines()[-1])
    assert printed["settings"] == 1 + len(other) and printed["checkpoint_step"] == 3
    assert "using step 3, the newest intact one" in captured.err
    table = (out / "table.md").read_text()
    for f in planner_fields:
        assert f"| {f.title} |" in table, f.name
    for f in fields.FIELDS:
        if f.learning_only:
            assert cli.main(["sweep", "--kind", "planner", "--checkpoint", str(smoke_run[0]), "--grid", f"{f.alias}=1",
                             "--out", str(tmp_path / "no")]) == 2
            err = capsys.readouterr().err.strip()
            assert "\n" not in err and "--kind learning" in err


def test_bench_protocol_times_the_train_protocol_itself(smoke_run, tmp_path):
    """`bench protocol` runs the learning job through the host loop: its last episode is the smoke
    `train` run's (same config, keys and steps), each phase timed once, and it leaves no folder."""
    from mjx_mbrl.cli.bench import bench_protocol
    from mjx_mbrl.core.config import Config

    _, rows = smoke_run
    row = bench_protocol(Config.smoke().validate(), 2, tmp_path / "bp")
    last = [r for r in rows if r["episode"] == rows[-1]["episode"]]
    assert row["last_episode"] == {"speed": [r["mean_speed_const"] for r in last], "fell": [r["fell"] for r in last]}
    assert (row["explore"]["calls"], row["train"]["calls"], row["collect"]["calls"]) == (1, 2, 1)
    assert not (tmp_path / "bp").exists()


class _Counting(host.Job):
    """A toy job for the loop alone: state = a counter array, step i adds i + 1, returns one row and
    hands the loop a file to write (file{i}, the total); each step records which checkpoints and
    files were complete when it began, and step `fail` raises."""

    kind, labels, ident = "model", [{"seed": 0}], {}

    def __init__(self, cfg, n, ckpt, fail=None):
        self.cfg, self.steps, self.ckpt, self.fail, self.seen = cfg, [f"s{i}" for i in range(n)], ckpt, fail, []
        self.files_seen, self.file_s = [], 0.0  # step i's file: file{i} holding its total

    def init(self):
        return {"n": jnp.zeros(3)}

    def template(self, done, meta):
        return {"n": jnp.zeros(3)}

    def step(self, i, state, emit):
        from mjx_mbrl.io import checkpoint

        self.seen.append(checkpoint.latest_step(self.ckpt))
        self.files_seen.append(sorted(p.name for p in self.ckpt.parent.glob("file*")))
        if i == self.fail:
            raise RuntimeError("step failed")
        n = state["n"] + (i + 1)
        write = lambda: (time.sleep(self.file_s), (self.ckpt.parent / f"file{i}").write_text(str(float(n[0]))))
        return host.StepResult({"n": n}, [{"seed": 0, "episode": i, "total": float(n[0])}], "", (write,))


def test_checkpoints_are_written_while_the_next_step_runs(tmp_path, monkeypatch):
    """With each save and file slowed to 0.3 s, step i + 1 starts before checkpoint i and step i's
    file are complete (it sees checkpoint i - 1 and files up to i - 2's), yet on_saved(k) comes only once
    step k and its file are complete, in order, and metrics.jsonl then holds the rows of steps
    1..k; every checkpoint and file holds the counter's analytic value sum(1..k). A step that fails
    leaves the step before it saved with its rows."""
    import numpy as np

    from mjx_mbrl.core.config import Config
    from mjx_mbrl.io import checkpoint

    real = checkpoint.save
    monkeypatch.setattr(checkpoint, "save", lambda *a, **kw: (time.sleep(0.3), real(*a, **kw)))
    cfg = Config.smoke()
    out = tmp_path / "run"
    job = _Counting(cfg, 4, out / "checkpoints")
    job.file_s = 0.3
    calls = []

    def on_saved(k):
        rows = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
        calls.append((k, checkpoint.latest_step(job.ckpt), [r["episode"] for r in rows],
                      (out / f"file{k - 1}").read_text()))

    res = host.run(job, host.Options(out, progress=False, video=False, on_saved=on_saved))
    assert job.seen == [None, None, 1, 2]  # step i + 1 began while checkpoint i was still being written
    assert job.files_seen == [[], [], ["file0"], ["file0", "file1"]]  # and step i's file
    assert calls == [(k, k, list(range(k)), str(k * (k + 1) / 2)) for k in (1, 2, 3, 4)]
    for k in (1, 2, 3, 4):
        assert float(np.asarray(checkpoint.restore(job.ckpt, {"n": np.zeros(3)}, k)["n"])[0]) == k * (k + 1) / 2
    assert [r["total"] for r in res.rows] == [1.0, 3.0, 6.0, 10.0]

    out2 = tmp_path / "failed"
    job = _Counting(cfg, 4, out2 / "checkpoints", fail=2)
    with pytest.raises(RuntimeError, match="step failed"):
        host.run(job, host.Options(out2, progress=False, video=False))
    assert checkpoint.steps(job.ckpt) == [1, 2]
    assert [json.loads(l)["episode"] for l in (out2 / "metrics.jsonl").read_text().splitlines()] == [0, 1]
