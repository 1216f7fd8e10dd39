"""experiments/*.py on small inputs whose answers are known: Fig. 7's thresholds and ratios on
made-up run folders (no compile)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write(folder: Path, rows):
    folder.mkdir(parents=True)
    (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_fig7_reads_thresholds_and_ratios_off_known_curves(tmp_path, capsys):
    """Model-based: 2 seeds x 3 episodes of 100 steps, returns -3, -2, -1 and -3, -1, -0.6 (no
    falls): final return -0.8, first reached (mean over seeds) at 300 steps; 0.55 m/s first at 200.
    PPO seed 0 evaluates -5, -1, -0.7 at 0, 1,000, 4,000 steps (reaches -0.8 at 4,000: ratio 13.3)
    and 0.2, 0.6, 0.6 m/s (0.55 at 1,000: ratio 5); seed 1 never reaches either."""
    fig7 = _load("fig7_sample_efficiency")
    mb = [{"seed": s, "episode": e, "env_steps": 100 * (e + 1), "return": r, "length": 100, "fell": False,
           "mean_speed_const": v}
          for s, (rets, speeds) in enumerate((([-3, -2, -1], [0.1, 0.5, 0.6]), ([-3, -1, -0.6], [0.2, 0.7, 0.6])))
          for e, (r, v) in enumerate(zip(rets, speeds))]
    ppo = [{"algo": "ppo", "seed": 0, "env_steps": n, "return": r, "mean_speed_const": v}
           for n, r, v in ((0, -5, 0.2), (1000, -1, 0.6), (4000, -0.7, 0.6))]
    ppo += [{"algo": "ppo", "seed": 1, "env_steps": n, "return": -4.0, "mean_speed_const": None} for n in (0, 2000)]
    _write(tmp_path / "mb", mb)
    _write(tmp_path / "ppo", ppo)
    res = fig7.main(["--mb", str(tmp_path / "mb"), "--ppo", str(tmp_path / "ppo"), "--preset", "smoke",
                     "--out", str(tmp_path / "out")])
    assert res["target_return"] == pytest.approx(-0.8)
    m, p = res["methods"]["model-based (this project)"], res["methods"]["PPO (Brax)"]
    assert (m["steps_to_mb_final_return"], m["steps_to_speed"], m["max_steps"]) == (300, 200, 300)
    assert (p["seeds"], p["reached_mb_final_return"], p["reached_speed"]) == (2, 1, 1)
    assert (p["steps_to_mb_final_return"], p["steps_to_speed"], p["max_steps"]) == (4000, 1000, 4000)
    assert (p["ratio_mb_final_return"], p["ratio_speed"]) == (13.3, 5.0)
    assert [s["final_return"] for s in p["per_seed"]] == [-0.7, -4.0]
    table = (tmp_path / "out" / "fig7_table.md").read_text()
    assert "| PPO (Brax) | 2 | 4,000 | 4,000 (1/2) | 13.3 | 1,000 (1/2) | 5.0 |" in table
    assert (tmp_path / "out" / "fig7.png").read_bytes()[:4] == b"\x89PNG"
