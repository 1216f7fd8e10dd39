"""Fig. 6c: asynchronous control. Without it (plan, then act, the robot waiting on the plan) the
speed saturates well below the target; with it the robot tracks the profile."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, sweep_settings

MARGIN = 0.1  # m/s


def summarize(folder: Path) -> dict:
    s = sweep_settings(Path(folder) / "sweep")
    base = s["base"]
    sync = s["mode=sync"]
    return {"async_speed": base["mean_speed_const_mean"], "sync_speed": sync["mean_speed_const_mean"],
            "async_return": base["return_mean"], "sync_return": sync["return_mean"]}


def status(v: dict) -> str:
    gap = v["async_speed"] - v["sync_speed"]
    return HOLDS if gap > MARGIN else IN_KIND if gap > 0 else NOT_REPRODUCED


def figure(folder: Path):
    p = Path(folder) / "sweep" / "fig6c_speed_tracking.png"
    return p if p.exists() else None


CLAIM = Claim(
    name="fig6c", title="Asynchronous control (Fig. 6c)",
    paper="Fig. 6c: without asynchronous control the speed saturates at about 0.4 m/s; with it the robot tracks 0.66 m/s",
    criterion=f"the last round's speed after the ramp with async control exceeds sync control's by more than {MARGIN} m/s "
              "(holds), by less (holds in kind), or not at all (not reproduced)",
    runs={s: (Run("sweep", "sweep", ("--kind", "learning", "--preset", s, "--each", "--grid", "mode=sync")),)
          for s in ("smoke", "laptop", "paper")},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=status, ours=lambda v: f"{v['async_speed']:.3f} vs {v['sync_speed']:.3f} m/s (async vs sync)",
    summarize=summarize, figure=figure)
