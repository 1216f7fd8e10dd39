"""Fig. 4: the robot learns to walk in 36 episodes (45,000 control steps): the learning curve, the
speed tracking of the last episode and its gait."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, last_episodes, spread

WALK = 0.55  # m/s after the ramp
PAPER_RETURN = -0.44


def summarize(folder: Path) -> dict:
    last = [rs[-1] for rs in last_episodes(Path(folder) / "train").values()]
    return {"speed_per_seed": [r["mean_speed_const"] for r in last], "return_per_seed": [r["return"] for r in last],
            "falls": sum(bool(r["fell"]) for r in last)}


def status(v: dict) -> str:
    sp = v["speed_per_seed"]
    if v["falls"] == 0 and min(sp) >= WALK:
        return HOLDS
    return IN_KIND if max(sp) >= WALK else NOT_REPRODUCED


def figure(folder: Path):
    p = Path(folder) / "train" / "speed_tracking.png"
    return p if p.exists() else None


CLAIM = Claim(
    name="fig4", title="Learning to walk (Fig. 4)",
    paper="Fig. 4: walking after 36 episodes (45,000 control steps); Table 1's chosen settings return -0.44",
    criterion=f"every seed's last episode at >= {WALK} m/s after the ramp, no fall (holds); some seed at it (holds in kind)",
    runs={s: (Run("train", "train", ("--preset", p)),) for s, p in
          (("smoke", "smoke"), ("laptop", "laptop_fast"), ("paper", "paper"))},
    seeds={"smoke": 2, "laptop": 1, "paper": 5},
    status=status, ours=lambda v: f"{spread(v['speed_per_seed'])} m/s, return {spread(v['return_per_seed'], 2)}",
    summarize=summarize, figure=figure)
