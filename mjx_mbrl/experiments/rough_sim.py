"""The learner on a simulator as rough as the paper's PyBullet Minitaur (observation delay, a DC
motor model, randomized physics, sensor noise), with a learner that knows its sensor delay. The
paper learned in such a simulator and on the robot; this claim is the project's own test of it."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, last_episodes, spread

WALK = 0.5  # m/s after the ramp, mean over seeds


def summarize(folder: Path) -> dict:
    last = [rs[-1] for rs in last_episodes(Path(folder) / "train").values()]
    return {"speed_per_seed": [r["mean_speed_const"] for r in last], "falls": sum(bool(r["fell"]) for r in last)}


def status(v: dict) -> str:
    mean = sum(v["speed_per_seed"]) / len(v["speed_per_seed"])
    return HOLDS if mean >= WALK and v["falls"] == 0 else IN_KIND if mean > 0.25 else NOT_REPRODUCED


SIM = ("--set", "sim.noise_vel=0.02", "--set", "sim.noise_rpy=0.005", "--set", "sim.noise_motor=0.002",
       "--set", "sim.obs_delay=3", "--set", "sim.motor_model=true", "--set", "sim.friction=0.8,1.5",
       "--set", "sim.base_mass=0.8,1.2", "--set", "sim.base_inertia=0.8,1.2", "--set", "sim.motor_strength=0.92,1.05",
       "--set", "model.obs_delay=3")

CLAIM = Claim(
    name="rough_sim", title="Learning on a rougher simulator", in_paper=False,
    paper="not a figure of the paper: its simulator had a 20 ms latency, a motor model and randomized physics",
    criterion=f"mean last-episode speed after the ramp >= {WALK} m/s with no fall (holds); > 0.25 m/s (holds in kind)",
    runs={"smoke": (Run("train", "train", ("--preset", "smoke", *SIM)),),
          "laptop": (Run("train", "train", ("--preset", "laptop_fast", *SIM, "--set", "loop.total_episodes=36")),),
          "paper": (Run("train", "train", ("--preset", "paper_sim")),)},
    seeds={"smoke": 2, "laptop": 4, "paper": 5},
    status=status, ours=lambda v: f"{spread(v['speed_per_seed'])} m/s, {v['falls']} falls", summarize=summarize)
