"""`mjx-mbrl reproduce`: every claim's runs at every scale are commands the real parser takes, in
an order where a checkpoint is written before it is read; a claim's summary of the shared smoke
run equals what its rows say; --dry-run prints and runs nothing."""

import json
import shutil

import pytest

from mjx_mbrl import experiments
from mjx_mbrl.cli import main as cli
from mjx_mbrl.cli import reproduce
from mjx_mbrl.experiments import fig4, less_data, spec


@pytest.mark.parametrize("name", experiments.MODULES)
def test_every_run_of_a_claim_is_a_valid_command(name, tmp_path):
    claim = experiments.get(name)
    parser = cli.build_parser()
    for scale in claim.runs:
        written = set()
        for run, argv in reproduce.commands(claim, scale, tmp_path, None, False):
            args = parser.parse_args(argv)  # exits (fails the test) on a bad flag or value
            assert args.verb == run.verb
            if run.after is not None:
                assert run.after in written, f"{name} {scale}: {run.folder} reads {run.after} before it is run"
                assert str(args.checkpoint) == str(tmp_path / run.after)
            if run.verb != "drive":
                assert str(args.out) == str(tmp_path / run.folder)
            written.add(run.folder)


def test_dry_run_prints_the_commands_and_writes_nothing(tmp_path, capsys):
    assert cli.main(["reproduce", "table1", "--scale", "smoke", "--dry-run", "--out", str(tmp_path / "r")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("mjx-mbrl train --preset smoke --seeds 2 --out ")
    assert lines[1].startswith("mjx-mbrl sweep --kind planner --each ") and f"--checkpoint {tmp_path}/r/table1/train" in lines[1]
    assert len(lines) == 2 and not (tmp_path / "r").exists()


def test_smoke_run_summaries_equal_their_rows(smoke_run, tmp_path):
    """fig4 and less_data read the shared smoke run as `reproduce` leaves it (DIR/NAME/train)."""
    out, rows = smoke_run
    shutil.copytree(out, tmp_path / "train", ignore=shutil.ignore_patterns("checkpoints*", ".lock"))
    last = {}
    for r in rows:
        if r["episode"] >= last.get(r["seed"], {"episode": -1})["episode"]:
            last[r["seed"]] = r
    v = fig4.summarize(tmp_path)
    assert v["speed_per_seed"] == [last[s]["mean_speed_const"] for s in sorted(last)]
    assert v["return_per_seed"] == [last[s]["return"] for s in sorted(last)]  # speeds are 0 at smoke sizes
    assert v["falls"] == sum(bool(last[s]["fell"]) for s in last)
    assert fig4.CLAIM.status(v) in spec.STATUSES
    w = less_data.claim_summarize(tmp_path)
    assert w["seeds"] == 2 and w["walking_at_last"] == sum(less_data.walks(last[s]) for s in last)
    json.dumps(v), json.dumps(w)  # a summary is JSON
