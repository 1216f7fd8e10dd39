"""docs/BENCHMARKS.md is generated from docs/results/benchmarks/*.json: the committed file is what
the summaries render to, byte for byte; a goal's status is computed (made-up figures with known
answers); a new measurement is one more entry in a section's file; every case and command the
summaries name still exists in the suite and the CLI."""

import json
import re
import shlex
import shutil
from pathlib import Path

from mjx_mbrl import experiments
from mjx_mbrl.cli import benchmarks
from mjx_mbrl.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
SUMMARIES = ROOT / "docs" / "results" / "benchmarks"
KEYS = {"figure", "value", "unit", "goal", "hardware", "date", "command", "case", "rows", "note"}


def _fig(value, goal=None, **kw):
    return {"figure": "f", "value": value, "unit": "ms", "goal": goal, "hardware": "h", "date": "2026-01-01",
            "command": "mjx-mbrl bench step", "case": None, "rows": None, "note": None, **kw}


def test_the_committed_report_is_what_the_summaries_render_to():
    text = (ROOT / "docs" / "BENCHMARKS.md").read_text()
    assert benchmarks.render(benchmarks.load(SUMMARIES)) == text, "run `mjx-mbrl reproduce --report`"
    assert len(text.splitlines()) < 300


def test_a_goal_is_met_or_missed_by_the_figure_itself():
    assert benchmarks.status(_fig(0.9, {"at_most": 1})) == "met"
    assert benchmarks.status(_fig(1.1, {"at_most": 1})) == "missed"
    assert benchmarks.status(_fig(1.0, {"at_most": 1})) == "met"  # the bound itself meets it
    assert benchmarks.status(_fig(2.5e6, {"at_least": 1e6})) == "met"
    assert benchmarks.status(_fig(9e5, {"at_least": 1e6})) == "missed"
    assert benchmarks.status(_fig([0.5, 1.2], {"at_most": 1})) == "missed"  # every end of a range counts
    assert benchmarks.status(_fig([0.5, 0.8], {"at_most": 1})) == "met"
    assert benchmarks.status(_fig(3.0)) == "" and benchmarks.status(_fig(3.0, {"text": "adopt if faster"})) == ""
    assert benchmarks.value_text(_fig(2459223, unit="")) == "2,459,223"
    assert benchmarks.value_text(_fig([137, 139], unit="s")) == "137-139 s"
    assert benchmarks.goal_text(_fig(1, {"at_least": 1000000}, unit="")) == ">= 1,000,000"


def test_a_new_measurement_is_one_more_entry_in_its_section(tmp_path):
    """An empty section says so; adding a figure to its file adds its row (status computed), its
    command once, and its note; sections come in their order, whatever the file names."""
    warp = {"section": "MuJoCo Warp physics", "order": 2, "about": "Warp beside JAX.", "figures": []}
    first = {"section": "Step", "order": 1, "about": "", "figures": [_fig(5.0, {"at_most": 1})]}
    (tmp_path / "a_warp.json").write_text(json.dumps(warp))
    (tmp_path / "z_step.json").write_text(json.dumps(first))
    before = benchmarks.render(benchmarks.load(tmp_path)).splitlines()
    assert before.index("## Step") < before.index("## MuJoCo Warp physics")
    assert before[before.index("## MuJoCo Warp physics") + 4] == "No figures measured yet."
    assert "| f | 5 ms | <= 1 ms | missed | h | 2026-01-01 | C1 |" in before
    warp["figures"] += [_fig(0.4, {"at_most": 1}, figure="control step, 192 robots, warp", command="mjx-mbrl bench x",
                             case="step-warp", note="measured once"),
                        _fig(0.6, None, figure="control step, 192 robots, jax", command="mjx-mbrl bench x",
                             case="step-warp")]
    (tmp_path / "a_warp.json").write_text(json.dumps(warp))
    after = benchmarks.render(benchmarks.load(tmp_path)).splitlines()
    k = after.index("## MuJoCo Warp physics")
    assert after[:k] == before[:before.index("## MuJoCo Warp physics")]  # the other section unchanged
    assert [l for l in after[k + 4:] if l] == ["| figure | ours | goal | status | hardware | date | command |",
                     "| --- | ---: | ---: | --- | --- | --- | --- |",
                     "| control step, 192 robots, warp [1] | 0.4 ms | <= 1 ms | met | h | 2026-01-01 | C1 |",
                     "| control step, 192 robots, jax | 0.6 ms |  |  | h | 2026-01-01 | C1 |",
                     "- C1: `mjx-mbrl bench x` (case `step-warp`)", "[1] measured once"]


def test_the_committed_summaries_name_what_exists():
    """Each figure has the summary's fields and a date; its case is a case of the suite or a claim
    that `reproduce` runs; its rows file is committed; its `mjx-mbrl` command still parses."""
    parser = cli.build_parser()
    sections = benchmarks.load(SUMMARIES)
    assert "MuJoCo Warp physics" in [s["section"] for s in sections]
    for s in sections:
        for f in s["figures"]:
            assert set(f) == KEYS, (s["section"], f["figure"])
            assert re.fullmatch(r"\d{4}-\d\d-\d\d", f["date"])
            case = f["case"]
            if case is not None:
                assert case in benchmarks.BY_NAME or (
                    case.startswith("reproduce:") and case.split(":", 1)[1] in experiments.MODULES), case
            if f["rows"] is not None:
                assert (ROOT / f["rows"]).is_file(), f["rows"]
            argv = shlex.split(f["command"])
            if argv[0] == "mjx-mbrl":
                parser.parse_args(argv[1:])  # exits (fails the test) on a flag the CLI no longer has


def test_reproduce_report_writes_both_documents(tmp_path, capsys):
    shutil.copytree(ROOT / "docs" / "results", tmp_path / "results")
    assert cli.main(["reproduce", "--report", "--docs", str(tmp_path)]) == 0
    assert (tmp_path / "BENCHMARKS.md").read_text() == (ROOT / "docs" / "BENCHMARKS.md").read_text()
    assert (tmp_path / "RESULTS.md").read_text() == (ROOT / "docs" / "RESULTS.md").read_text()
