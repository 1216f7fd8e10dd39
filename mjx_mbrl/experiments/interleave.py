"""Sec. 2: interleaving data collection and model training matters. The same 45,000 control steps
collected by exploration alone (one MPC round at the end) give a slower gait."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, last_episodes

MARGIN = 0.1  # m/s


def _speed(folder: Path) -> float:
    last = [r for rs in last_episodes(folder, 3).values() for r in rs]
    return sum(r["mean_speed_const"] for r in last) / len(last)


def summarize(folder: Path) -> dict:
    return {"interleaved_speed": _speed(Path(folder) / "interleaved"),
            "explore_only_speed": _speed(Path(folder) / "explore_only")}


def status(v: dict) -> str:
    gap = v["interleaved_speed"] - v["explore_only_speed"]
    return HOLDS if gap > MARGIN else IN_KIND if gap > 0 else NOT_REPRODUCED


def _runs(preset: str, explore: int):
    return (Run("interleaved", "train", ("--preset", preset)),
            Run("explore_only", "train", ("--preset", preset, "--set", f"explore.episodes={explore}")))


CLAIM = Claim(
    name="interleave", title="Interleaving collection and training",
    paper="Sec. 2: the model is retrained on all data after every round of collection, rather than fitted once",
    criterion=f"the last 3 episodes' speed after the ramp, interleaved, exceeds exploration-only's by more than {MARGIN} m/s",
    runs={"smoke": _runs("smoke", 4), "laptop": _runs("laptop", 33), "paper": _runs("paper", 33)},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=status, ours=lambda v: f"{v['interleaved_speed']:.3f} vs {v['explore_only_speed']:.3f} m/s",
    summarize=summarize)
