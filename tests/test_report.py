"""The claims registry and the report generator: statuses from made-up summaries with known
answers, the rendered table and sections, and the committed docs/RESULTS.md rebuilt byte for byte
from the committed summaries."""

import json
from pathlib import Path

import pytest

from mjx_mbrl.experiments import claims, fig5_turn, fig6a, fig6c, report, spec, table1
from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED

DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_committed_results_md_is_the_generated_one():
    cs = claims()
    want = report.render(cs, report.load_summaries(DOCS / "results", cs))
    assert (DOCS / "RESULTS.md").read_text() == want, "run `mjx-mbrl reproduce --report`"
    assert len(want.splitlines()) < 400


def test_every_claim_has_a_committed_summary_and_runs_at_each_scale():
    cs = claims()
    for name, c in cs.items():
        s = json.loads((DOCS / "results" / name / "summary.json").read_text())
        assert s["claim"] == name and c.status(spec.primary(s)["values"]) in spec.STATUSES
        assert set(c.runs) <= set(spec.SCALES) and "paper" in c.runs
        for f in s["files"] + ([s["figure"]] if s.get("figure") else []):
            assert list((DOCS / "results").glob(f)), f"{name}: {f} is not committed"


@pytest.mark.parametrize("values, want", [
    ({"async_speed": 0.62, "sync_speed": 0.44}, HOLDS),
    ({"async_speed": 0.50, "sync_speed": 0.45}, IN_KIND),
    ({"async_speed": 0.40, "sync_speed": 0.45}, NOT_REPRODUCED)])
def test_fig6c_status(values, want):
    assert fig6c.status(values) == want


def test_fig6a_status_reads_each_ablation_against_the_base_std():
    r = {"base": -0.4, "n=1": -0.6, "mode=sync": -1.4, "tg=False": -0.7}
    sd = {"base": 0.1, "n=1": 0.1, "mode=sync": 0.1, "tg=False": 0.1}
    assert fig6a.status({"return": r, "std": sd}) == HOLDS
    assert fig6a.status({"return": {**r, "tg=False": -0.3}, "std": sd}) == IN_KIND  # 2 of 3 worse
    assert fig6a.status({"return": {**r, "tg=False": -0.3, "n=1": -0.2}, "std": sd}) == NOT_REPRODUCED


def test_table1_row_status_on_a_known_row():
    paper = {1: -2.0, 3: -0.9, 5: -0.44, 10: -0.43}
    std = {k: 0.05 for k in paper}
    assert table1.row_status({1: -2.5, 3: -0.6, 5: -0.35, 10: -0.40}, std, paper, 5) == HOLDS
    # 3 no worse than 5 here, but 1 is the worst and 5 within one std of the best: in kind
    assert table1.row_status({1: -2.5, 3: -0.34, 5: -0.35, 10: -0.40}, std, paper, 5) == IN_KIND
    assert table1.row_status({1: -0.3, 3: -0.34, 5: -0.9, 10: -0.40}, std, paper, 5) == NOT_REPRODUCED


def test_fig5_turn_status_counts_seeds_in_range_each_direction():
    assert fig5_turn.status({"turn_left": [14, 16, 12, 18, 15], "turn_right": [-14, -16, -12, -18, -3]}) == HOLDS
    assert fig5_turn.status({"turn_left": [14, 16, 2, 1, 0], "turn_right": [-14, -16, -1, -2, 0]}) == IN_KIND
    assert fig5_turn.status({"turn_left": [-6, 1, 4, -1, 11], "turn_right": [-13, -11, -8, -6, 3]}) == NOT_REPRODUCED


def _made_up():
    c = fig6c.CLAIM
    s = {"claim": "fig6c", "notes": ["a note"], "files": ["fig6c/x/"], "figure": "fig6c/x/f.png", "measurements": [
        {"label": "small", "scale": "laptop", "hardware": "CPU", "date": "2000-01-02", "seeds": 2, "result": "r2",
         "values": {"async_speed": 0.3, "sync_speed": 0.35}},
        {"label": "big", "scale": "paper", "hardware": "GPU", "date": "2000-01-01", "seeds": 5, "result": "r1",
         "values": {"async_speed": 0.6, "sync_speed": 0.4}, "command": "mjx-mbrl sweep ...", "primary": True}]}
    return {"fig6c": c}, {"fig6c": s}


def test_report_renders_the_primary_measurement_in_the_table():
    """The primary (not the first) measurement sets status, scale, hardware and date; the other
    scale is named; the section has the criterion, every measurement, the figure and the notes."""
    cs, ss = _made_up()
    text = report.render(cs, ss)
    lines = text.splitlines()
    top = lines.index("| claim | paper | ours | status | scale | hardware | date |")
    assert lines[top + 2] == ("| [Asynchronous control (Fig. 6c)](#fig6c) | Fig. 6c | 0.600 vs 0.400 m/s (async vs sync) "
                              "| holds | paper (also laptop) | GPU | 2000-01-01 |")
    assert "| small | laptop | CPU | 2000-01-02 | 2 | r2 |" in lines
    assert "| big | paper | GPU | 2000-01-01 | 5 | r1 (`mjx-mbrl sweep ...`) |" in lines
    assert "![Asynchronous control (Fig. 6c)](results/fig6c/x/f.png)" in lines and "- a note" in lines
    assert any(line.startswith("**Paper.** Fig. 6c") and "**Criterion.** the last round" in line for line in lines)
    ss["fig6c"]["measurements"][1]["values"]["async_speed"] = 0.3  # below sync now
    assert "| not reproduced | paper (also laptop) |" in report.render(cs, ss)
