"""Fig. 5: a model trained to walk forward plans a new task zero-shot: walking backward."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, load

TOL = 0.1  # m/s


def summarize(folder: Path) -> dict:
    s = load(Path(folder) / "backward" / "summary.json")
    return {"speed": s["mean_speed_const"], "target": s["desired_speed_const"], "falls": s["falls"]}


def status(v: dict) -> str:
    err = abs(v["speed"] - v["target"])
    return HOLDS if err <= TOL and v["falls"] == 0 else IN_KIND if v["speed"] < 0 else NOT_REPRODUCED


def _runs(preset: str):
    return (Run("train", "train", ("--preset", preset)),
            Run("backward", "zero-shot", ("--task", "backward"), after="train"))


CLAIM = Claim(
    name="fig5_backward", title="Zero-shot: walking backward (Fig. 5)",
    paper="Sec. 5 / Fig. 5: the forward-trained model walks backward at -0.3 m/s with no new data",
    criterion=f"mean speed over the constant part within {TOL} m/s of -0.3, no fall (holds); backward at all (holds in kind)",
    runs={"smoke": _runs("smoke"), "laptop": _runs("laptop_fast"), "paper": _runs("paper")},
    seeds={"smoke": 2, "laptop": 1, "paper": 5},
    status=status, ours=lambda v: f"{v['speed']:.3f} m/s (target {v['target']})",
    summarize=summarize, figure=lambda f: Path(f) / "backward" / "speed_tracking.png")
