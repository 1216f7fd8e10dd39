"""Fig. 5: a model trained to walk forward plans a turn zero-shot, with the paper's yaw-rate reward."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, rows

TARGET, TOL, SHARE, SOME = 15.0, 5.0, 0.8, 0.4


def summarize(folder: Path) -> dict:
    out = {}
    for task, sign in (("turn_left", 1), ("turn_right", -1)):
        out[task] = [r["mean_yaw_rate_const"] for r in rows(Path(folder) / task)]
    return out


def status(v: dict) -> str:
    share = {t: sum(abs(abs(y) - TARGET) <= TOL and (y > 0) == (t == "turn_left") for y in v[t]) / len(v[t])
             for t in ("turn_left", "turn_right")}
    if min(share.values()) >= SHARE:
        return HOLDS
    mean = {t: sum(v[t]) / len(v[t]) for t in share}
    return IN_KIND if mean["turn_left"] > 0 > mean["turn_right"] and min(share.values()) >= SOME else NOT_REPRODUCED


def _runs(preset: str):
    return (Run("train", "train", ("--preset", preset)),
            Run("turn_left", "zero-shot", ("--task", "turn_left"), after="train"),
            Run("turn_right", "zero-shot", ("--task", "turn_right"), after="train"))


def _ours(v: dict) -> str:
    return " / ".join(f"{t} {sum(v[t]) / len(v[t]):+.1f}" for t in ("turn_left", "turn_right")) + " deg/s mean"


CLAIM = Claim(
    name="fig5_turn", title="Zero-shot: turning (Fig. 5)",
    paper="Sec. 5 / Fig. 5: the forward-trained model turns left and right at 15 deg/s with no new data",
    criterion=f"yaw rate at constant speed within {TARGET:.0f} +- {TOL:.0f} deg/s in the right direction for "
              f"{SHARE:.0%} of the seeds, each direction (holds); both directions right in mean and {SOME:.0%} of the seeds in range (holds in kind)",
    runs={"smoke": _runs("smoke"), "laptop": _runs("laptop_fast"), "paper": _runs("paper")},
    seeds={"smoke": 2, "laptop": 5, "paper": 5},
    status=status, ours=_ours, summarize=summarize,
    figure=lambda f: Path(f) / "turn_left" / "xy.png")
