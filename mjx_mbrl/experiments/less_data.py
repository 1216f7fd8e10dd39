"""Walking from less data: for each learning run (a lever), the control steps each seed
needs to first walk (an MPC episode at >= 0.55 m/s after the ramp without a fall), their median and
90th percentile over seeds, the seeds walking at episode 18 (22,500 control steps, half the paper's
data) and at the last episode, where 90 % of the seeds walk in every episode from then on (the
goal's 58 of 64), the falls, and the learning curves side by side.

    python -m mjx_mbrl.experiments.less_data paper=runs/paper fast=runs/fast --out runs/levers

Each argument is NAME=PATH, PATH a run folder or its metrics.jsonl, or several joined by commas
(runs of one lever with other --seed values: their seeds are kept apart, not merged by label).
Control steps are the run's own count of collected transitions (`env_steps`, so a fall's shortened
episode counts as what it collected); a seed that never walks counts as infinitely many (the
percentile is then "not reached"). Writes levers.json, levers.md (the table) and levers.png.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from mjx_mbrl.io import plots, results

SPEED = 0.55
HALF = 18  # episodes: 22,500 control steps of 1,250
MOST = 0.9  # the share of seeds in the goal (58 of 64)


def read(path: Path) -> dict[int, list[dict]]:
    """Rows of a run, per seed in episode order."""
    path = path / "metrics.jsonl" if path.is_dir() else path
    seeds: dict[int, list[dict]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            seeds.setdefault(r["seed"], []).append(r)
    return {s: sorted(rs, key=lambda r: r["episode"]) for s, rs in sorted(seeds.items())}


def walks(r: dict) -> bool:
    return r["kind"] != "explore" and r["mean_speed_const"] >= SPEED and not r["fell"]


def summary(seeds: dict[int, list[dict]]) -> dict:
    first = np.array([next((r["env_steps"] for r in rs if walks(r)), np.inf) for rs in seeds.values()])
    n = len(seeds)

    def pct(q):  # None where the percentile reaches into the seeds that never walk
        reached = first[np.isfinite(first)]
        v = float(np.percentile(np.where(np.isfinite(first), first, 1e18), q))
        return int(round(v)) if reached.size and v <= reached.max() else None

    at = lambda i: sum(len(rs) > i and walks(rs[i]) for rs in seeds.values())
    last = [rs[-1] for rs in seeds.values()]
    episodes = min(len(rs) for rs in seeds.values())
    held = [at(i) >= math.ceil(MOST * n) for i in range(episodes)]
    # the first episode from which MOST of the seeds walk in every later one: its median control steps
    since = next((i for i in range(episodes) if all(held[i:])), None)
    most_from = None if since is None else int(np.median([rs[since]["env_steps"] for rs in seeds.values()]))
    return {"seeds": n, "episodes": episodes,
            "first_walk_median": pct(50), "first_walk_p90": pct(90),
            "walking_at_18": at(HALF - 1), "walking_at_last": sum(walks(r) for r in last),
            "most_walking_from": most_from,
            "final_speed": round(float(np.mean([r["mean_speed_const"] for r in last])), 3),
            "mpc_falls": sum(r["fell"] for rs in seeds.values() for r in rs if r["kind"] != "explore")}


def curve(seeds: dict[int, list[dict]]):
    """(episodes (E,), control steps (E,) mean over seeds, speed after the ramp per seed (S, E))."""
    e = min(len(rs) for rs in seeds.values())
    steps = np.mean([[r["env_steps"] for r in rs[:e]] for rs in seeds.values()], axis=0)
    return np.arange(1, e + 1), steps, np.array([[r["mean_speed_const"] for r in rs[:e]] for rs in seeds.values()])


def table(res: dict[str, dict]) -> str:
    fmt = lambda v: "not reached" if v is None else f"{v:,}"
    lines = ["| lever | seeds | first walk: median | p90 | walking at ep. 18 | at the last ep. | "
             f"{MOST * 100:.0f} % walking from | final speed (m/s) | MPC falls |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, s in res.items():
        lines.append(f"| {name} | {s['seeds']} | {fmt(s['first_walk_median'])} | {fmt(s['first_walk_p90'])} | "
                     f"{s['walking_at_18']}/{s['seeds']} | {s['walking_at_last']}/{s['seeds']} | "
                     f"{fmt(s['most_walking_from'])} | {s['final_speed']:.3f} | {s['mpc_falls']} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="NAME=PATH[,PATH...]",
                   help="a lever's name and its run folders or metrics.jsonl files")
    p.add_argument("--out", type=Path, default=Path("runs/levers"))
    a = p.parse_args(argv)
    runs = {}
    for arg in a.runs:
        name, sep, paths = arg.partition("=")
        paths = [Path(x) for x in paths.split(",")]
        if not sep or not all(x.exists() for x in paths):
            p.error(f"{arg!r}: expected NAME=PATH[,PATH...] with existing run folders or metrics.jsonl files")
        runs[name] = {(i, s): rs for i, x in enumerate(paths) for s, rs in read(x).items()}
    res = {name: summary(seeds) for name, seeds in runs.items()}
    a.out.mkdir(parents=True, exist_ok=True)
    results.write_json(a.out / "levers.json", res)
    results.write_text(a.out / "levers.md", table(res))
    plots.plot_data_efficiency(a.out / "levers.png", {n: curve(s)[1:] for n, s in runs.items()}, SPEED, HALF * 1250)
    print(table(res), end="")
    return res


if __name__ == "__main__":
    main()


# --- the claim ------------------------------------------------------------------------------------
from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run  # noqa: E402


def claim_summarize(folder: Path) -> dict:
    s = summary(read(Path(folder) / "train" / "metrics.jsonl"))
    return {"walking_at_half": s["walking_at_18"], "walking_at_last": s["walking_at_last"], "seeds": s["seeds"],
            "falls": s["mpc_falls"]}


def claim_status(v: dict) -> str:
    need = MOST * v["seeds"]
    if v["walking_at_half"] >= need and v["walking_at_last"] >= need and v["falls"] == 0:
        return HOLDS
    return IN_KIND if v["walking_at_half"] > 0 else NOT_REPRODUCED


CLAIM = Claim(
    name="less_data", title="Walking from half the data", in_paper=False,
    paper="not a figure of the paper (36 episodes, 45,000 control steps); the project's goal: walk from half of them",
    criterion=f"at least {MOST:.0%} of the seeds walk (>= {SPEED} m/s after the ramp, no fall) by 22,500 control steps "
              "(episode 18) and at the last episode, no MPC fall (holds); some seed by 22,500 (holds in kind)",
    runs={"smoke": (Run("train", "train", ("--preset", "smoke")),),
          "laptop": (Run("train", "train", ("--preset", "laptop_fast")),),
          "paper": (Run("train", "train", ("--preset", "fast")),)},
    seeds={"smoke": 2, "laptop": 10, "paper": 64},
    status=claim_status,
    ours=lambda v: f"{v['walking_at_half']}/{v['seeds']} walking at 22,500 steps, {v['walking_at_last']}/{v['seeds']} at the end",
    summarize=claim_summarize)
