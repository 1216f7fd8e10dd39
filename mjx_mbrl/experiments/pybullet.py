"""The paper's protocol on PyBullet's Minitaur (the paper's simulator: its URDF and motor model),
stepped from Python, one seed."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, rows

PAPER_RETURN, TOL, WALK = -0.44, 0.2, 0.55


def summarize(folder: Path) -> dict:
    rs = sorted(rows(Path(folder) / "train"), key=lambda r: r["episode"])
    last5 = rs[-5:]  # fewer where the run has fewer episodes (smoke)
    return {"last_speed": rs[-1]["mean_speed_const"], "last5_return": sum(r["return"] for r in last5) / len(last5),
            "falls_last5": sum(bool(r["fell"]) for r in last5)}


def status(v: dict) -> str:
    if v["last_speed"] >= WALK and v["last5_return"] >= PAPER_RETURN - TOL:
        return HOLDS
    return IN_KIND if v["last_speed"] >= WALK or v["last5_return"] >= PAPER_RETURN - TOL else NOT_REPRODUCED


CLAIM = Claim(
    name="pybullet", title="Learning on PyBullet's Minitaur",
    paper="Table 1 (simulation, PyBullet): the chosen settings return -0.44 over 5 episodes of the final model",
    criterion=f"last episode at >= {WALK} m/s and the last 5 episodes' mean return within {TOL} of -0.44 (holds); one of the two (holds in kind)",
    runs={s: (Run("train", "train", ("--robot", "pybullet", "--preset", p), seeds=False),)
          for s, p in (("smoke", "smoke"), ("laptop", "laptop"), ("paper", "paper"))},
    seeds={"smoke": 1, "laptop": 1, "paper": 1},
    status=status, ours=lambda v: f"last {v['last_speed']:.3f} m/s, last 5 return {v['last5_return']:.2f}",
    summarize=summarize)
