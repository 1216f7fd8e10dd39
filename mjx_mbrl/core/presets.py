"""The presets: each is the changes it makes to the paper's defaults, section -> field -> value
(the defaults of core/config.py are the paper's numbers). `Config.paper()`, `Config.laptop()` ...
and `config.preset(name)` build a Config from them; the sections' meaning is config.py's."""

from __future__ import annotations


def merged(*changes: dict) -> dict:
    """The presets' changes one after another: a later preset's field wins."""
    out: dict = {}
    for c in changes:
        for section, fields in c.items():
            out[section] = {**out.get(section, {}), **fields}
    return out


PAPER: dict = {}

# The paper protocol (36 episodes) sized for a 2-core CPU: a CEM of 3 x 200 x 50 (1/5 of the
# paper's model steps per plan, the planner being most of the CPU time) and shorter training
# (n = 10, 500 updates of 128 windows per round); robot, TG, task, model, control timing and
# latency as in the paper. Walks at ~0.55 m/s in ~4 minutes (docs/RESULTS.md).
LAPTOP = {"model": dict(multi_step=10, batch_size=128, epochs=10, steps_per_epoch=50),
          "cem": dict(iterations=3, population=200, elites=20, horizon=50)}

# The laptop preset with the data-saving levers, `train`'s default: one exploration episode, a
# retrain after every MPC episode, an ensemble of 3 members of 86 units (together about one
# 256-unit network's products), the carried rollout in the planner (cem.rollout=fused off a GPU)
# and in the multi-step loss (model.loss_rollout=carried), a CEM of 5 x 120 x 50 (about the
# laptop's 3 x 200 x 50 in CPU time: more iterations, fewer samples) and 18 episodes (22,500
# control steps, half the paper's). Measured on 10 seeds (docs/RESULTS.md, "Walking from less
# data"): every seed at >= 0.5 m/s without a fall from its 13th episode on.
LAPTOP_FAST = merged(LAPTOP, {"model": dict(ensemble=3, hidden=(86,), loss_rollout="carried"),
                              "explore": dict(episodes=1),
                              "loop": dict(total_episodes=18, episodes_per_round=1),
                              "cem": dict(iterations=5, population=120, elites=12, rollout="fused")})

# The paper preset on a simulator as rough as PyBullet's Minitaur envs of the paper's group
# (minitaur_reactive_env / minitaur_trotting_env defaults, and minitaur_env_randomizer): their
# 20 ms control latency as 3 control steps (18 ms), their accurate motor model (the DC motor's
# torque-speed limits), friction 0.8-1.5x, base mass 0.8-1.2x (inertia with it), and motor
# strength 0.92-1.05x (their battery 14.8-16.8 V against the 16 V nominal). PyBullet adds no
# sensor noise by default; the small noise here (2 cm/s, 0.005 rad, 0.002 rad) stands for motion
# capture, IMU and encoders. The learner knows its sensor delay (model.obs_delay = 3):
# transitions are paired with the action that produced them and the planner catches the late
# observation up through the actions executed since.
PAPER_SIM = {"model": dict(obs_delay=3),
             "sim": dict(noise_vel=0.02, noise_rpy=0.005, noise_motor=0.002, obs_delay=3, motor_model=True,
                         friction=(0.8, 1.5), base_mass=(0.8, 1.2), base_inertia=(0.8, 1.2),
                         motor_strength=(0.92, 1.05))}

# The paper preset with the levers that cut the data (docs/RESULTS.md, "Walking from less data"):
# one exploration episode instead of 3, a retrain after every MPC episode instead of every 3 (35
# rounds of 1), and an ensemble of 3 models planned through their mean. Measured at paper sizes
# over 64 seeds (H200): the median seed first walks at 15,000 control steps against the paper
# preset's 27,500, 63 of 64 seeds walk at 22,500 steps (episode 18) and at the end of the 36
# episodes, no fall; one seed never walks.
FAST = {"model": dict(ensemble=3), "explore": dict(episodes=1), "loop": dict(episodes_per_round=1)}

# `fast`'s levers on `paper_sim`'s rough robot and delay-aware learner.
FAST_SIM = merged(PAPER_SIM, FAST)

# For tests: every size small.
SMOKE = {"task": dict(episode_time=0.6),
         "model": dict(hidden=(32,), multi_step=3, batch_size=16, epochs=2, steps_per_epoch=5, val_every=2,
                       val_windows=16),
         "buffer": dict(capacity=4),
         "explore": dict(episodes=1),
         "loop": dict(total_episodes=4, episodes_per_round=3),
         "cem": dict(iterations=2, population=16, elites=4, horizon=24),
         "mpc": dict(replan_every=12, latency=4)}

CHANGES = {"paper": PAPER, "paper_sim": PAPER_SIM, "laptop": LAPTOP, "laptop_fast": LAPTOP_FAST, "fast": FAST,
           "fast_sim": FAST_SIM, "smoke": SMOKE}
