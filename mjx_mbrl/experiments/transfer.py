"""MJX -> PyBullet: an MJX prior (`train`), its zero-shot drives on PyBullet (`drive --virtual`,
one per seed), the prior adapted on 9 PyBullet episodes per seed (`train --robot pybullet
--init-from`) and PyBullet from scratch (`train --robot pybullet`): PyBullet speed after the ramp
per PyBullet episode, and the transfer criterion per seed (>= 0.55 m/s at the 6th PyBullet episode
with no fall in any adapted episode, and a 9th-episode return at least the from-scratch run's last,
its 36th at the laptop and paper scales)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, last_episodes, load, rows
from mjx_mbrl.io import plots

SPEED, WITHIN, AFTER = 0.55, 6, 9
SEEDS = 5  # adapted seeds: adapt_K starts from the prior's run K
NEED = 4  # of 5 seeds


def adapted(folders: list[Path]) -> dict:
    """Per seed (folder): speeds, returns and falls of its PyBullet episodes, in order."""
    runs = [sorted(rows(f), key=lambda r: r["episode"]) for f in folders]
    return {"speed": np.array([[r["mean_speed_const"] for r in rs] for rs in runs]),
            "return": np.array([[r["return"] for r in rs] for rs in runs]),
            "fell": np.array([[r["fell"] for r in rs] for rs in runs])}


def goal(run: dict, scratch_return: float) -> list[bool]:
    """Per seed: walks at the WITHIN-th episode, no fall in any, AFTER-th return >= scratch's last."""
    s, r, f = run["speed"], run["return"], run["fell"]
    return [bool(s[i, WITHIN - 1] >= SPEED and not f[i].any() and r[i, AFTER - 1] >= scratch_return)
            for i in range(len(s))]


def _scratch(folder: Path) -> list[dict]:
    return sorted(rows(Path(folder) / "scratch"), key=lambda r: r["episode"])


def summarize(folder: Path) -> dict:
    """The claim's values off its run folders: the prior's last MJX episode per seed (mjx), the
    zero-shot drives (zeroshot_K/drive.json, as `reproduce` keeps a drive's printed record), the
    adapted runs (adapt_K) per seed and per PyBullet episode, and the from-scratch run (scratch)."""
    f = Path(folder)
    scratch = _scratch(f)
    run = adapted([f / f"adapt_{k}" for k in range(SEEDS)])
    met = goal(run, scratch[-1]["return"])
    drives = [load(f / f"zeroshot_{k}" / "drive.json") for k in range(SEEDS)]
    return {"goal_met": sum(met), "met": met,
            "speed": run["speed"].tolist(), "return": run["return"].tolist(),
            "falls": [int(x) for x in run["fell"].sum(1)],
            "zero_shot": {"speed": [d["mean_speed_const"] for d in drives], "return": [d["return"] for d in drives],
                          "falls": sum(bool(d["fell"]) for d in drives)},
            "scratch": {"episodes": len(scratch), "last_speed": scratch[-1]["mean_speed_const"],
                        "last_return": scratch[-1]["return"], "falls": sum(bool(r["fell"]) for r in scratch)},
            "mjx_speed": [rs[-1]["mean_speed_const"] for rs in last_episodes(f / "mjx").values()]}


def figure(folder: Path) -> Path:
    """transfer.png: from scratch, the adapted seeds (mean +- sd) and the zero-shot drives, per PyBullet episode."""
    f = Path(folder)
    v = summarize(f)
    path = f / "transfer.png"
    plots.plot_transfer(path, [r["mean_speed_const"] for r in _scratch(f)], {"adapted": np.array(v["speed"])},
                        {"virtual": v["zero_shot"]["speed"]}, SPEED)
    return path


def claim_status(v: dict) -> str:
    met = v["goal_met"]
    return HOLDS if met >= NEED else IN_KIND if met >= NEED - 1 else NOT_REPRODUCED


def _runs(preset: str, prior_episodes: int):
    """The prior's last `prior_episodes` episodes (36: all of the laptop and paper runs'; smoke's
    run holds 4) join the 9 PyBullet episodes in the adapted run's buffer."""
    adapt = ("--robot", "pybullet", "--preset", preset, "--prior-episodes", str(prior_episodes),
             "--set", f"buffer.capacity={prior_episodes + AFTER}", "--set", "explore.episodes=0",
             "--set", f"loop.total_episodes={AFTER}")
    return (Run("mjx", "train", ("--preset", preset)),
            *(Run(f"zeroshot_{k}", "drive", ("--robot", "pybullet", "--virtual", "--run", str(k), "--seed", str(k)),
                  seeds=False, after="mjx") for k in range(SEEDS)),
            *(Run(f"adapt_{k}", "train", (*adapt, "--init-from", "{out}/mjx", "--init-run", str(k), "--seed", str(k)),
                  seeds=False) for k in range(SEEDS)),
            Run("scratch", "train", ("--robot", "pybullet", "--preset", preset), seeds=False))


CLAIM = Claim(
    name="transfer", title="From MJX to PyBullet's Minitaur", in_paper=False,
    paper="not a figure of the paper (it went from PyBullet to the robot); the project's test of a simulator gap",
    criterion=f"adapted on 9 PyBullet episodes: >= 0.55 m/s at the 6th, no fall in any, the 9th return at least the "
              f"from-scratch run's 36th, for {NEED} of 5 seeds (holds); for {NEED - 1} (holds in kind)",
    runs={"smoke": _runs("smoke", 4), "laptop": _runs("laptop", 36), "paper": _runs("paper", 36)},
    seeds={"smoke": SEEDS, "laptop": SEEDS, "paper": SEEDS},
    status=claim_status, ours=lambda v: f"{v['goal_met']}/5 seeds meet the goal",
    summarize=summarize, figure=figure)
