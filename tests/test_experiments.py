"""The registry's analysis modules (mjx_mbrl/experiments) on small inputs whose answers are known: Fig. 7's thresholds and ratios on
made-up run folders (no compile)."""

import importlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _load(name):
    return importlib.import_module(f"mjx_mbrl.experiments.{name}")


def _write(folder: Path, rows):
    folder.mkdir(parents=True)
    (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_fig7_reads_thresholds_and_ratios_off_known_curves(tmp_path, capsys):
    """Model-based: 2 seeds x 3 episodes of 100 steps, returns -3, -2, -1 and -3, -1, -0.6 (no
    falls): final return -0.8, first reached (mean over seeds) at 300 steps; 0.55 m/s first at 200.
    PPO seed 0 evaluates -5, -1, -0.7 at 0, 1,000, 4,000 steps (reaches -0.8 at 4,000: ratio 13.3)
    and 0.2, 0.6, 0.6 m/s (0.55 at 1,000: ratio 5); seed 1 never reaches either."""
    fig7 = _load("fig7")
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


def test_data_efficiency_reads_first_walks_and_counts_off_known_rows(tmp_path):
    """3 seeds x 20 episodes of 1,250 steps (episode 0 explores). Seed 0 walks (>= 0.55 m/s, no
    fall) from episode 4 on (first at 5 x 1,250 = 6,250 steps); seed 1 reaches 0.6 m/s at episode 9
    but falls there (an episode of 500 steps), so walks first at episode 10 (9 x 1,250 + 500 + 1,250
    = 13,000 collected steps); seed 2 never walks. Median first walk: 13,000; 90th percentile: not
    reached. At episode 18 (index 17): seeds 0 and 1 walk; at the last: the same; MPC falls: 1."""
    de = _load("less_data")
    rows, steps = [], {0: 0, 1: 0, 2: 0}
    for s in range(3):
        for e in range(20):
            fell = s == 1 and e == 9
            steps[s] += 500 if fell else 1250
            v = (0.6 if e >= 4 else 0.3) if s == 0 else (0.6 if e >= 9 else 0.3) if s == 1 else 0.4
            rows.append({"seed": s, "episode": e, "kind": "explore" if e == 0 else "mpc", "env_steps": steps[s],
                         "mean_speed_const": v, "fell": fell})
    _write(tmp_path / "run", rows)
    res = de.main([f"lever={tmp_path / 'run'}", "--out", str(tmp_path / "out")])["lever"]
    assert (res["first_walk_median"], res["first_walk_p90"]) == (13000, None)
    assert (res["walking_at_18"], res["walking_at_last"], res["mpc_falls"], res["episodes"]) == (2, 2, 1, 20)
    assert res["final_speed"] == pytest.approx((0.6 + 0.6 + 0.4) / 3, abs=1e-3)
    assert res["most_walking_from"] is None  # 90 % of 3 seeds is all 3, and seed 2 never walks
    assert "| lever | 3 | 13,000 | not reached | 2/3 | 2/3 | not reached | 0.533 | 1 |" in (tmp_path / "out" / "levers.md").read_text()
    assert (tmp_path / "out" / "levers.png").read_bytes()[:4] == b"\x89PNG"
    # the same seeds from two runs (seed 2 as seed 0 of another --seed): three seeds, the same figures
    _write(tmp_path / "a", [r for r in rows if r["seed"] < 2])
    _write(tmp_path / "b", [dict(r, seed=0) for r in rows if r["seed"] == 2])
    both = de.main([f"lever={tmp_path / 'a'},{tmp_path / 'b'}", "--out", str(tmp_path / "out_ab")])["lever"]
    assert both == res
    # seed 2 walking at episode 10 once, then from 12 on: all three walk in every episode from
    # index 12, where seeds 0 and 2 have collected 13 x 1,250 = 16,250 steps and seed 1 (one fall of
    # 500) 15,500: median 16,250 (index 10, where all three walk too, is not held at 11)
    for r in rows:
        if r["seed"] == 2 and (r["episode"] >= 12 or r["episode"] == 10):
            r["mean_speed_const"] = 0.6
    _write(tmp_path / "run2", rows)
    res = de.main([f"lever={tmp_path / 'run2'}", "--out", str(tmp_path / "out2")])["lever"]
    assert res["most_walking_from"] == 16250
