"""The argument parser: every verb's flags, the shared ones from the table in cli/flags.py."""

from __future__ import annotations

import argparse
import inspect
from pathlib import Path

from mjx_mbrl.cli import benchverb, reproduce
from mjx_mbrl.cli.flags import add, output, positive_float
from mjx_mbrl.run.fields import fields_help

SET_MODEL_SHAPE = "override a field of the checkpoint's config that leaves the model's shape alone"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mjx-mbrl",
        description="Model-based RL for the Minitaur quadruped (Yang et al., CoRL 2019) on MuJoCo MJX.")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    _demo_args(sub)
    _train_args(sub)
    _zero_shot_args(sub)
    _drive_args(sub)
    _baseline_args(sub)
    _sweep_args(sub)
    _render_args(sub)
    benchverb.add_args(sub)
    reproduce.add_args(sub)
    return p


def _demo_args(sub) -> None:
    """Run the open-loop trajectory generators (zero residuals, nominal phase rate) in MJX,
    render the gait offscreen to an MP4 and plot leg extension against time over two TG periods."""
    d = sub.add_parser(
        "demo", help="open-loop TG gait: MP4 and extension-vs-time plot (paper Fig. 3b)",
        description=_demo_args.__doc__)
    add(d, "--out", out=output("runs/demo"))
    d.add_argument("--seconds", type=positive_float, default=3.0, help="rollout length (default: 3)")
    add(d, "--seed", "--preset", "--no-video", seed="PRNG seed of the initial state (default: 0)")


def _train_args(sub) -> None:
    """The paper's learning loop: initial exploration episodes, then rounds of MPC episodes
    (async control) through the learned model, retraining on all data after each round. K seeds
    run vmapped (in one process, or over several: below). Writes metrics.jsonl, checkpoints/,
    learning_curve.png, speed_tracking.png, gait.png and last_episode.mp4 to --out."""
    t = sub.add_parser(
        "train", help="learn to walk from scratch: explore, then alternate MPC collection and retraining",
        description=_train_args.__doc__)
    add(t, "--preset", preset=dict(default="laptop_fast", help="laptop_fast (default: a small run for a CPU, 18 episodes), laptop (the paper's 36 "
                        "episodes at those sizes), paper (the paper's sizes), paper_sim (paper on a rougher "
                        "simulator, delay-aware learner), fast (paper with the data-saving levers: walks from about "
                        "half the data) or smoke (tests)"))
    add(t, "--seeds", "--out", "--resume", "--seed", "--no-video", "--no-progress", "--tensorboard", "--set",
        seeds="seeds run in parallel (default: 1)", out=output("runs/train"),
        resume="continue the run in --out from its last checkpoint",
        set="override a config field, e.g. --set cem.horizon=50 (repeatable)")
    t.add_argument("--robot", choices=["mjx", "pybullet"], default="mjx",
                   help="mjx (default: the MJX Minitaur, in one jitted graph) or pybullet (PyBullet's "
                        "Minitaur stepped from Python, one seed; needs the pybullet extra)")
    pr = t.add_argument_group(
        "from simulator to robot (--robot pybullet)",
        "Start from a model learned in MJX instead of from scratch (with --set explore.episodes=0 the "
        "prior plans the first round). The run folder's checkpoints record where the prior came from.")
    pr.add_argument("--init-from", type=Path, default=None, metavar="RUN_DIR",
                    help="an MJX `train` folder: its newest intact checkpoint's model (weights, normaliser, "
                         "optimiser state) is where training starts")
    pr.add_argument("--init-run", type=int, default=0, metavar="K", help="which of its runs (seeds) (default: 0)")
    pr.add_argument("--prior-episodes", type=int, default=0, metavar="N",
                    help="also put its newest N episodes in the buffer as prior data, trained on with the "
                         "robot's; the buffer is first in, first out, so they go first once it is full "
                         "(default: 0)")
    _distributed_args(t)


def _distributed_args(p) -> None:
    g = p.add_argument_group(
        "several processes (jax.distributed)",
        "Run as one of several processes (one per host or per GPU) sharing one device mesh; every "
        "process runs the same command, process 0 writes the files. Under SLURM (srun) or Open MPI, "
        "--distributed finds the others itself; by hand, give all three of --coordinator, "
        "--num-processes and --process-id (or MJX_MBRL_COORDINATOR, MJX_MBRL_NUM_PROCESSES, "
        "MJX_MBRL_PROCESS_ID; MJX_MBRL_DISTRIBUTED=1 for --distributed).")
    g.add_argument("--distributed", action="store_true", help="join the processes the cluster launcher started")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT", help="process 0's address and a free port")
    g.add_argument("--num-processes", type=int, default=None, metavar="N", help="processes in all")
    g.add_argument("--process-id", type=int, default=None, metavar="I", help="this process's index, 0..N-1")


def _drive_args(sub) -> None:
    """Load a `train` checkpoint's model and drive one episode of the robot from Python with the
    asynchronous controller: a control thread steps the robot every control step on the wall
    clock while a planning thread plans from the state predicted for the plan's start, with the
    latency it measures (or, --virtual, an exact latency of mpc.latency steps). Prints the
    episode's metrics, plan latencies, late plan entries, steps without a plan and control
    overruns as JSON."""
    d = sub.add_parser(
        "drive", help="one MPC episode of a trained model on a host-side robot, on the wall clock",
        description=_drive_args.__doc__)
    d.add_argument("--checkpoint", type=Path, required=True, help="a train --out folder")
    d.add_argument("--robot", choices=["mjx", "pybullet"], default="pybullet", help="(default: pybullet)")
    d.add_argument("--virtual", action="store_true", help="a virtual clock instead of the wall clock")
    add(d, "--seed", seed="PRNG seed of the reset and the planner (default: 0)")
    d.add_argument("--run", type=int, default=0, metavar="K",
                   help="drive the model of the checkpoint's run K (its K-th seed; default: 0)")
    add(d, "--set", set=SET_MODEL_SHAPE + ", e.g. --set cem.population=100 for a planner that fits the "
                        "control step (repeatable)")


def _zero_shot_args(sub) -> None:
    """Load the model and normaliser from a `train` checkpoint and run the MPC controller with a
    new task's reward in MJX. Collects no data and trains nothing. Writes metrics.jsonl,
    summary.json, speed_tracking.png, xy.png, zero_shot.mp4 and rollout_latest.npz to --out.
    Tasks: forward, backward, turn_left, turn_right, speed:<v> (e.g. speed:0.4), and any
    registered with mjx_mbrl.tasks.register."""
    z = sub.add_parser(
        "zero-shot", help="plan for a new reward through a trained model (no new data, no training)",
        description=_zero_shot_args.__doc__)
    z.add_argument("--checkpoint", type=Path, required=True, help="a train --out folder or its checkpoints/")
    z.add_argument("--task", required=True, help="task name (see above)")
    z.add_argument("--episodes", type=int, default=1, help="episodes per seed (default: 1)")
    add(z, "--seeds", "--out", "--seed", "--no-video", "--set",
        seeds="evaluation seeds; seed k plans through training seed k mod N's model (default: 1)",
        out=output("runs/zero_shot"),
        set=SET_MODEL_SHAPE + ", e.g. --set task.yaw_rate=10 or --set cem.population=200 (repeatable)")


def _baseline_args(sub) -> None:
    """Train Brax's PPO or SAC (brax.training.agents) on the Minitaur as a Brax environment
    (mjx_mbrl.brax_env: the same robot, TG action space, observation history and task
    reward as `train`; a fall ends the episode and scores as standing still after it).
    Seeds run one after another; hyperparameters are the config's ppo.* / sac.* fields.
    Writes metrics.jsonl (one row per evaluation: env_steps, return, task_return,
    mean_speed_const, fall_rate), checkpoints/ (orbax, the policies), learning_curve.png,
    rollout_latest.npz, final_policy.mp4 and summary.json to --out.
    Example: mjx-mbrl baseline --algo ppo --steps 50000000 --seeds 3"""
    bl = sub.add_parser(
        "baseline", help="model-free baselines on the same robot: Brax PPO or SAC (paper Fig. 7)",
        formatter_class=argparse.RawDescriptionHelpFormatter, description=inspect.cleandoc(_baseline_args.__doc__))
    bl.add_argument("--algo", required=True, help="ppo or sac")
    bl.add_argument("--steps", type=int, required=True, help="environment (control) steps per seed")
    add(bl, "--seeds", "--preset", seeds="seeds, trained one after another (default: 1)",
        preset="config preset: robot, task and ppo/sac sizes (default: paper)")
    bl.add_argument("--task", default=None, help="task to learn (default: the preset's, forward)")
    add(bl, "--out", "--resume", "--seed", "--no-video", "--no-progress", "--tensorboard", "--set",
        out=dict(default=None, help="output folder (default: runs/baseline_ALGO)"),
        resume="continue in --out after its last finished seed",
        set="override a config field, e.g. --set ppo.num_envs=2048 or --set tg.enabled=false "
            "(the raw-motor variant: 8 leg-pose commands, no TG) (repeatable)")


def _sweep_args(sub) -> None:
    w = sub.add_parser(
        "sweep", help="ablation sweeps: settings x seeds in one vmapped graph (paper Table 1, Fig. 6)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run a grid of settings x K seeds as one vmapped, jitted computation per phase, "
                    "sharded over all devices (of every process, with --distributed).\n"
                    "  --kind planner   one trained model (--checkpoint from `train`), --episodes evaluation\n"
                    "                   episodes per setting and seed (Table 1)\n"
                    "  --kind learning  the whole learning run per setting and seed (Fig. 6a; from --preset)\n"
                    "Sweepable fields (alias or config name):\n" + fields_help() + "\n"
                    "Writes results.csv (one row per setting and seed), summary.csv (mean, std over seeds),\n"
                    "table.md (Table 1 layout), summary.json and PNGs (learning_curves.png, and where the\n"
                    "grid varies them fig6b_open_loop.png, fig6c_speed_tracking.png, fig6d_swing.png).\n"
                    "Example: mjx-mbrl sweep --kind planner --checkpoint runs/train --each \\\n"
                    "  --grid iterations=1,3,5,10 --grid gamma=0,0.3,0.5,0.9 --grid horizon=25,50,75,100 --seeds 5")
    w.add_argument("--kind", choices=["planner", "learning"], required=True, help="planner or learning sweep")
    w.add_argument("--grid", action="append", default=[], metavar="FIELD=V1,V2,...",
                   help="values of one field (repeatable; the grid is their product unless --each)")
    w.add_argument("--each", action="store_true",
                   help="vary one field at a time around the base setting instead of the product")
    w.add_argument("--checkpoint", type=Path, default=None, help="planner: a train --out folder or its checkpoints/")
    add(w, "--preset", "--set", "--seeds", preset="learning: config preset (default: paper)",
        set="override a base-config field (repeatable); planner: fields that leave the model's shape alone",
        seeds=dict(default=5, help="seeds per setting (default: 5)"))
    w.add_argument("--episodes", type=int, default=5, help="planner: evaluation episodes per setting and seed (default: 5)")
    add(w, "--out", "--resume", out=output("runs/sweep"), resume="continue the sweep in --out from its last saved phase")
    w.add_argument("--no-pad", action="store_true",
                   help="compile one graph per distinct (horizon, iterations, n) instead of padding to the largest")
    add(w, "--seed", "--no-progress", "--tensorboard")
    _distributed_args(w)


def _render_args(sub) -> None:
    """Render one episode of a saved rollout (rollout_latest.npz from train, zero-shot or
    baseline, rollout_group*.npz or runs/group*/rollout_latest.npz from sweep) offscreen at
    real-time speed with a camera that follows the robot."""
    r = sub.add_parser(
        "render", help="render a saved rollout to MP4 (optionally two side by side)",
        description=_render_args.__doc__)
    r.add_argument("rollout", type=Path,
                   help="a rollout file, or a run folder (its rollout_latest.npz: for a `baseline` run, "
                        "the final policies' evaluation episodes)")
    r.add_argument("--compare", type=Path, default=None, help="a second rollout, rendered beside the first")
    add(r, "--seed", seed="seed (run) index (default: 0)")
    r.add_argument("--compare-seed", type=int, default=None,
                   help="run index in --compare (default: --seed); a sweep's rollout files hold its runs in "
                        "order (setting, seed), e.g. --compare the same file --compare-seed 1")
    r.add_argument("--episode", type=int, default=-1, help="episode index within the file (default: last)")
    add(r, "--out", out=output("rollout.mp4", "MP4 path"))
