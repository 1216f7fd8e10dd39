"""Command line: `mjx-mbrl demo | train | zero-shot | sweep | render | bench`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjx_mbrl.cli import benchmarks, reproduce
from mjx_mbrl.io.checkpoint import CheckpointError
from mjx_mbrl.core.config import LOSS_ROLLOUTS, PRESETS, TRAIN_DTYPES, ConfigError
from mjx_mbrl.run.fields import fields_help


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _choice_list(*known: str):
    """An argparse type: a comma-separated list of some of `known`."""
    def parse(text: str) -> list[str]:
        values = [v for v in text.split(",") if v]
        if not values or any(v not in known for v in values):
            raise argparse.ArgumentTypeError(f"expected some of {','.join(known)}, got {text!r}")
        return values
    return parse


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _preset_arg(p) -> None:
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="config preset (default: paper)")


def _bench_config_args(p) -> None:
    _preset_arg(p)
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a config field (repeatable), as in train")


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
    _bench_args(sub)
    reproduce.add_args(sub)
    return p


def _demo_args(sub) -> None:
    d = sub.add_parser(
        "demo", help="open-loop TG gait: MP4 and extension-vs-time plot (paper Fig. 3b)",
        description="Run the open-loop trajectory generators (zero residuals, nominal phase rate) "
                    "in MJX, render the gait offscreen to an MP4 and plot leg extension against "
                    "time over two TG periods.")
    d.add_argument("--out", type=_out_path, default=Path("runs/demo"), help="output folder (default: runs/demo)")
    d.add_argument("--seconds", type=_positive_float, default=3.0, help="rollout length (default: 3)")
    d.add_argument("--seed", type=int, default=0, help="PRNG seed of the initial state (default: 0)")
    _preset_arg(d)
    d.add_argument("--no-video", action="store_true", help="skip the MP4 (no OpenGL needed)")


def _train_args(sub) -> None:
    t = sub.add_parser(
        "train", help="learn to walk from scratch: explore, then alternate MPC collection and retraining",
        description="The paper's learning loop: initial exploration episodes, then rounds of MPC "
                    "episodes (async control) through the learned model, retraining on all data after "
                    "each round. K seeds run vmapped (in one process, or over several: below). Writes metrics.jsonl, checkpoints/, "
                    "learning_curve.png, speed_tracking.png, gait.png and last_episode.mp4 to --out.")
    t.add_argument("--preset", choices=sorted(PRESETS), default="laptop_fast",
                   help="laptop_fast (default: a small run for a CPU, 18 episodes), laptop (the paper's 36 "
                        "episodes at those sizes), paper (the paper's sizes), paper_sim (paper on a rougher "
                        "simulator, delay-aware learner), fast (paper with the data-saving levers: walks from about "
                        "half the data) or smoke (tests)")
    t.add_argument("--seeds", type=int, default=1, help="seeds run in parallel (default: 1)")
    t.add_argument("--out", type=_out_path, default=Path("runs/train"), help="output folder (default: runs/train)")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    t.add_argument("--seed", type=int, default=0, help="base PRNG seed (default: 0)")
    t.add_argument("--no-video", action="store_true", help="skip the MP4 (no OpenGL needed)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--tensorboard", action="store_true",
                    help="also write the metrics rows as TensorBoard scalars (OUT/tensorboard/<run>/)")
    t.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a config field, e.g. --set cem.horizon=50 (repeatable)")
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
    d = sub.add_parser(
        "drive", help="one MPC episode of a trained model on a host-side robot, on the wall clock",
        description="Load a `train` checkpoint's model and drive one episode of the robot from Python "
                    "with the asynchronous controller: a control thread steps the robot every control "
                    "step on the wall clock while a planning thread plans from the state predicted for "
                    "the plan's start, with the latency it measures (or, --virtual, an exact latency "
                    "of mpc.latency steps). Prints the episode's metrics, plan latencies, late plan "
                    "entries, steps without a plan and control overruns as JSON.")
    d.add_argument("--checkpoint", type=Path, required=True, help="a train --out folder")
    d.add_argument("--robot", choices=["mjx", "pybullet"], default="pybullet", help="(default: pybullet)")
    d.add_argument("--virtual", action="store_true", help="a virtual clock instead of the wall clock")
    d.add_argument("--seed", type=int, default=0, help="PRNG seed of the reset and the planner (default: 0)")
    d.add_argument("--run", type=int, default=0, metavar="K",
                   help="drive the model of the checkpoint's run K (its K-th seed; default: 0)")
    d.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a field of the checkpoint's config that leaves the model's shape alone, "
                        "e.g. --set cem.population=100 for a planner that fits the control step (repeatable)")


def _zero_shot_args(sub) -> None:
    z = sub.add_parser(
        "zero-shot", help="plan for a new reward through a trained model (no new data, no training)",
        description="Load the model and normaliser from a `train` checkpoint and run the MPC "
                    "controller with a new task's reward in MJX. Collects no data and trains nothing. "
                    "Writes metrics.jsonl, summary.json, speed_tracking.png, xy.png, zero_shot.mp4 and "
                    "rollout_latest.npz to --out. Tasks: forward, backward, turn_left, turn_right, "
                    "speed:<v> (e.g. speed:0.4), and any registered with mjx_mbrl.tasks.register.")
    z.add_argument("--checkpoint", type=Path, required=True, help="a train --out folder or its checkpoints/")
    z.add_argument("--task", required=True, help="task name (see above)")
    z.add_argument("--episodes", type=int, default=1, help="episodes per seed (default: 1)")
    z.add_argument("--seeds", type=int, default=1,
                   help="evaluation seeds; seed k plans through training seed k mod N's model (default: 1)")
    z.add_argument("--out", type=_out_path, default=Path("runs/zero_shot"), help="output folder (default: runs/zero_shot)")
    z.add_argument("--seed", type=int, default=0, help="base PRNG seed (default: 0)")
    z.add_argument("--no-video", action="store_true", help="skip the MP4 (no OpenGL needed)")
    z.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a field of the checkpoint's config that leaves the model's shape "
                        "alone, e.g. --set task.yaw_rate=10 or --set cem.population=200 (repeatable)")


def _baseline_args(sub) -> None:
    bl = sub.add_parser(
        "baseline", help="model-free baselines on the same robot: Brax PPO or SAC (paper Fig. 7)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Train Brax's PPO or SAC (brax.training.agents) on the Minitaur as a Brax environment\n"
                    "(mjx_mbrl.brax_env: the same robot, TG action space, observation history and task\n"
                    "reward as `train`; a fall ends the episode and scores as standing still after it).\n"
                    "Seeds run one after another; hyperparameters are the config's ppo.* / sac.* fields.\n"
                    "Writes metrics.jsonl (one row per evaluation: env_steps, return, task_return,\n"
                    "mean_speed_const, fall_rate), checkpoints/ (orbax, the policies), learning_curve.png,\n"
                    "rollout_latest.npz, final_policy.mp4 and summary.json to --out.\n"
                    "Example: mjx-mbrl baseline --algo ppo --steps 50000000 --seeds 3")
    bl.add_argument("--algo", required=True, help="ppo or sac")
    bl.add_argument("--steps", type=int, required=True, help="environment (control) steps per seed")
    bl.add_argument("--seeds", type=int, default=1, help="seeds, trained one after another (default: 1)")
    bl.add_argument("--preset", choices=sorted(PRESETS), default="paper",
                    help="config preset: robot, task and ppo/sac sizes (default: paper)")
    bl.add_argument("--task", default=None, help="task to learn (default: the preset's, forward)")
    bl.add_argument("--out", type=_out_path, default=None, help="output folder (default: runs/baseline_ALGO)")
    bl.add_argument("--resume", action="store_true", help="continue in --out after its last finished seed")
    bl.add_argument("--seed", type=int, default=0, help="base PRNG seed (default: 0)")
    bl.add_argument("--no-video", action="store_true", help="skip the MP4 (no OpenGL needed)")
    bl.add_argument("--no-progress", action="store_true", help="no progress bar")
    bl.add_argument("--tensorboard", action="store_true",
                    help="also write the metrics rows as TensorBoard scalars (OUT/tensorboard/<run>/)")
    bl.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override a config field, e.g. --set ppo.num_envs=2048 or --set tg.enabled=false "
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
    w.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="learning: config preset (default: paper)")
    w.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a base-config field (repeatable); planner: fields that leave the model's shape alone")
    w.add_argument("--seeds", type=int, default=5, help="seeds per setting (default: 5)")
    w.add_argument("--episodes", type=int, default=5, help="planner: evaluation episodes per setting and seed (default: 5)")
    w.add_argument("--out", type=_out_path, default=Path("runs/sweep"), help="output folder (default: runs/sweep)")
    w.add_argument("--resume", action="store_true", help="continue the sweep in --out from its last saved phase")
    w.add_argument("--no-pad", action="store_true",
                   help="compile one graph per distinct (horizon, iterations, n) instead of padding to the largest")
    w.add_argument("--seed", type=int, default=0, help="base PRNG seed (default: 0)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument("--tensorboard", action="store_true",
                    help="also write the metrics rows as TensorBoard scalars (OUT/tensorboard/<run>/)")
    _distributed_args(w)


def _render_args(sub) -> None:
    r = sub.add_parser(
        "render", help="render a saved rollout to MP4 (optionally two side by side)",
        description="Render one episode of a saved rollout (rollout_latest.npz from train, zero-shot or "
                    "baseline, rollout_group*.npz or runs/group*/rollout_latest.npz from sweep) offscreen "
                    "at real-time speed with a camera that follows the robot.")
    r.add_argument("rollout", type=Path,
                   help="a rollout file, or a run folder (its rollout_latest.npz: for a `baseline` run, "
                        "the final policies' evaluation episodes)")
    r.add_argument("--compare", type=Path, default=None, help="a second rollout, rendered beside the first")
    r.add_argument("--seed", type=int, default=0, help="seed (run) index (default: 0)")
    r.add_argument("--compare-seed", type=int, default=None,
                   help="run index in --compare (default: --seed); a sweep's rollout files hold its runs in "
                        "order (setting, seed), e.g. --compare the same file --compare-seed 1")
    r.add_argument("--episode", type=int, default=-1, help="episode index within the file (default: last)")
    r.add_argument("--out", type=_out_path, default=Path("rollout.mp4"), help="MP4 path (default: rollout.mp4)")


def _bench_args(sub) -> None:
    b = sub.add_parser("bench", help="speed measurements", description="Speed measurements.")
    bsub = b.add_subparsers(dest="what", required=True, metavar="WHAT")
    bs = bsub.add_parser(
        "step", help="MJX physics steps/s and compile time vs number of envs",
        description="Time vmapped MJX control steps (nominal TG action) for each batch size.")
    bs.add_argument("--envs", type=_int_list, default=[1, 64, 1024],
                    help="comma-separated batch sizes (default: 1,64,1024)")
    bs.add_argument("--steps", type=int, default=100, help="control steps per timed run (default: 100)")
    bs.add_argument("--impl", type=lambda s: s.split(","), default=None, metavar="jax,warp",
                    help="physics implementations to time side by side (default: the config's sim.impl)")
    _bench_config_args(bs)
    bs.add_argument("--json", action="store_true", help="print one JSON object per batch size")
    bt = bsub.add_parser(
        "train", help="dynamics-model training throughput (windows/s)",
        description="Time Adam updates of the multi-step loss on a buffer the size of the paper "
                    "protocol (36 x 1250 steps); the validation pass of each epoch is included.")
    bt.add_argument("--multi-step", type=_int_list, default=[20], help="n values (default: 20)")
    bt.add_argument("--batch", type=_int_list, default=[256], help="batch sizes (default: 256)")
    bt.add_argument("--updates", type=int, default=50, help="updates per epoch (default: 50)")
    bt.add_argument("--epochs", type=int, default=1,
                    help="epochs per timed phase, each with its validation pass (default: 1; the paper's "
                         "round: --epochs 20 --updates 100)")
    bt.add_argument("--seeds", type=_int_list, default=[1], help="models trained vmapped, each on its own "
                    "buffer, as the learning loop does (default: 1)")
    bt.add_argument("--dtype", type=_choice_list(*TRAIN_DTYPES), default=["float32"],
                    help="model.train_dtype values: float32, bfloat16 (default: float32)")
    bt.add_argument("--unroll", type=_int_list, default=[1], help="model.loss_unroll values (default: 1)")
    bt.add_argument("--loss-rollout", type=_choice_list(*LOSS_ROLLOUTS), default=None,
                    help="model.loss_rollout values: step, carried (default: the preset's)")
    bt.add_argument("--repeats", type=int, default=3, help="timed runs of each setting, interleaved (default: 3)")
    bt.add_argument("--trace", type=Path, default=None, metavar="DIR",
                    help="write a jax.profiler trace of the first setting at the first --seeds to DIR")
    _bench_config_args(bt)
    bt.add_argument("--json", action="store_true", help="print one JSON object per setting")
    bp = bsub.add_parser(
        "plan", help="wall time of one CEM plan and the latency it implies",
        description="Median wall time of one CEM plan through the learned model at the preset's "
                    "sizes (paper: 5 iterations x 400 samples x 75 steps, MLP 256 tanh), alone and "
                    "vmapped over seeds, with the latency in control steps it implies, so that "
                    "mpc.latency can be set from a measured number.")
    bp.add_argument("--seeds", type=_int_list, default=[1, 128], help="vmapped plans (default: 1,128)")
    bp.add_argument("--repeats", type=int, default=30, help="timed runs (default: 30)")
    _bench_config_args(bp)
    bp.add_argument("--unroll", type=_int_list, default=[1], help="scan unroll values to try (default: 1)")
    bp.add_argument("--rollout", type=_choice_list("xla", "fused", "fused-bf16", "fused_sample", "fused_sample-bf16"),
                    default=["xla", "fused"],
                    help="planner rollouts to time side by side: xla, fused, fused_sample (the sampling in the "
                         "kernel too), -bf16 (with bfloat16 products) (default: xla,fused)")
    bp.add_argument("--block", type=_int_list, default=None,
                    help="samples per kernel program to try for the fused rollouts (default: cem.fused_block)")
    bp.add_argument("--json", action="store_true", help="print one JSON object per setting")
    bc = bsub.add_parser(
        "checkpoint", help="checkpoint save/restore time and what the checksums cost",
        description="Save and restore a run state of the preset's sizes (random values) through orbax, "
                    "and time the SHA-256 checksums that each save writes and each restore verifies; then "
                    "the host loop's I/O between steps of --step-s seconds over that state, saving in line "
                    "and in the background.")
    bc.add_argument("--seeds", type=_int_list, default=[1, 5], help="runs in the state (default: 1,5)")
    _bench_config_args(bc)
    bc.add_argument("--dir", type=Path, default=Path("bench_checkpoint"),
                    help="scratch folder, removed afterwards (default: ./bench_checkpoint)")
    bc.add_argument("--step-s", type=float, default=1.0, metavar="S",
                    help="length of each host-loop step (s) the saves may overlap (default: 1)")
    bc.add_argument("--json", action="store_true", help="print one JSON object per seed count")
    bpr = bsub.add_parser(
        "protocol", help="where the time of a learning run goes (compile, phases, host I/O, planning)",
        description="Run the whole learning protocol of the preset (as `train` does, without its files) "
                    "for each seed count, timing every phase device-synchronised (a phase kind's first "
                    "call includes its compile) and the host I/O after it (checkpoint, rollout archive, "
                    "metrics); then split a collect phase into planning and simulation, each measured "
                    "alone at the same batch.")
    bpr.add_argument("--seeds", type=_int_list, default=[5], help="seed counts (default: 5)")
    _bench_config_args(bpr)
    bpr.add_argument("--no-compile-ahead", action="store_true",
                     help="compile each phase at its first call, not during exploration")
    bpr.add_argument("--dir", type=Path, default=Path("bench_protocol"),
                     help="scratch folder, removed afterwards (default: ./bench_protocol)")
    benchmarks.add_args(bsub)



def _out_problem(path: Path, folder: bool) -> str | None:
    """Why `path` cannot be written as an output folder (or, folder=False, file), before any work:
    a file is made and removed in the folder (or the nearest one that exists), as permissions alone
    do not tell (root, or a system folder such as /proc)."""
    if path.exists():
        if folder != path.is_dir():
            return "exists and is not a folder" if folder else "is a folder; give a file name"
        return None if _writable(path if folder else path.parent) else "is not writable"
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is a file, not a folder"
    return None if _writable(parent) else f"cannot write in {parent}"


def _writable(folder: Path) -> bool:
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".mjx-mbrl-probe-"):
            return True
    except OSError:
        return False


def _out_path(text: str) -> Path:
    """An argparse type: an output path, not empty (an empty one would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path names no folder; give one (e.g. runs/train)")
    return Path(text)


def _dumps(obj, **kw) -> str:
    from mjx_mbrl.io.results import dumps  # imported late: it pulls in mujoco, whose GL check main() words

    return dumps(obj, **kw)


def enable_compilation_cache() -> None:
    """Persist XLA compiles across runs (MJX compiles take many seconds): those over JAX's
    jax_persistent_cache_min_compile_time_secs (default 1 s; its environment variable sets it)."""
    import os

    import jax

    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjx_mbrl" / "jax"
    jax.config.update("jax_compilation_cache_dir", os.environ.get("JAX_COMPILATION_CACHE_DIR", str(default)))


def main(argv: list[str] | None = None, on_saved=None) -> int:
    """The command line. on_saved (for `train` and `sweep`): called after each checkpoint with the
    number of phases or episode batches saved (tests use it to stop a run as a kill would)."""
    args = build_parser().parse_args(argv)
    try:
        import mujoco  # noqa: F401  (fails at import when MUJOCO_GL names an unusable backend)
    except Exception as e:
        import os

        print(f"mjx-mbrl: cannot import mujoco with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} "
              f"({type(e).__name__}: {e}); set MUJOCO_GL=egl (after apt-get install libegl1 "
              f"libegl-mesa0 libgl1-mesa-dri) or unset it", file=sys.stderr)
        return 2
    out = getattr(args, "out", None)
    problem = out is not None and _out_problem(out, folder=args.verb != "render")
    if problem:
        print(f"mjx-mbrl: --out {out}: {problem}", file=sys.stderr)
        return 2
    if hasattr(args, "distributed"):
        from mjx_mbrl.core import devices

        try:
            devices.initialize(args.coordinator, args.num_processes, args.process_id, args.distributed)
        except ValueError as e:
            print(f"mjx-mbrl: {e}", file=sys.stderr)
            return 2
    enable_compilation_cache()
    try:
        if args.verb == "demo":
            return _demo(args)
        if args.verb == "train":
            return _train(args, on_saved)
        if args.verb == "zero-shot":
            return _zero_shot(args)
        if args.verb == "render":
            return _render(args)
        if args.verb == "sweep":
            return _sweep(args, on_saved)
        if args.verb == "baseline":
            return _baseline(args, on_saved)
        if args.verb == "bench":
            return _bench(args)
        if args.verb == "reproduce":
            return reproduce.run(args, main, build_parser())
        if args.verb == "drive":
            return _drive(args)
    except ConfigError as e:
        print(f"mjx-mbrl: config error: {e}", file=sys.stderr)
        return 2
    except CheckpointError as e:
        print(f"mjx-mbrl: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a full disk, a folder gone read-only: what was saved before stays intact
        print(f"mjx-mbrl: {e.strerror or e}{f': {e.filename}' if e.filename else ''}", file=sys.stderr)
        return 1
    return 1


def _options(args, on_saved=None, out=None):
    """The host loop's options from the common flags."""
    from mjx_mbrl.run.host import Options

    return Options(Path(out or args.out), resume=getattr(args, "resume", False),
                   progress=not getattr(args, "no_progress", False), video=not getattr(args, "no_video", False),
                   seed=args.seed, on_saved=on_saved, tensorboard=getattr(args, "tensorboard", False))


def _check_fits(cfgs, runs: int, episodes: int | None = None) -> None:
    """Refuse sizes whose arrays cannot fit the devices' memory (ConfigError), before any compile:
    `runs` runs of the largest of `cfgs` (one config, or a grid's settings)."""
    from mjx_mbrl.core import devices

    needs = [devices.run_bytes(c, runs, episodes) for c in ([cfgs] if hasattr(cfgs, "cem") else cfgs)]
    devices.check_fits(max(needs, key=lambda n: sum(n.values())))


def _zero_shot(args) -> int:
    from mjx_mbrl.baselines import brax_train
    from mjx_mbrl.run import zeroshot

    if args.seeds < 1 or args.episodes < 1:
        print("mjx-mbrl: --seeds and --episodes must be positive", file=sys.stderr)
        return 2
    source = brax_train.policy_source if brax_train.is_policy(args.checkpoint) else zeroshot.model_source
    print(_dumps(zeroshot.zero_shot(args.checkpoint, args.task, args.episodes, args.seeds, args.out,
                                    video=not args.no_video, seed0=args.seed, overrides=args.set, source=source),
                 indent=1))
    return 0


def _sweep(args, on_saved=None) -> int:
    from mjx_mbrl.run import sweep

    if args.seeds < 1 or args.episodes < 1:
        print("mjx-mbrl: --seeds and --episodes must be positive", file=sys.stderr)
        return 2
    if args.kind == "planner":
        from mjx_mbrl.run.runner import trained_config

        if args.checkpoint is None:
            print("mjx-mbrl: --kind planner needs --checkpoint (a train --out folder)", file=sys.stderr)
            return 2
        grid = sweep.parse_grid(trained_config(args.checkpoint, args.set), args.grid, "planner", args.each)
        _check_fits(grid.settings, args.seeds * len(grid.settings), episodes=1)
        result = sweep.planner(grid, args.checkpoint, args.seeds, args.episodes, _options(args, on_saved),
                               pad=not args.no_pad)
    else:
        from mjx_mbrl.core.config import preset

        if args.checkpoint is not None:
            print("mjx-mbrl: --kind learning trains from scratch; --checkpoint is for --kind planner", file=sys.stderr)
            return 2
        grid = sweep.parse_grid(preset(args.preset).override(args.set).validate(), args.grid, "learning", args.each)
        _check_fits(grid.settings, args.seeds * len(grid.settings))
        result = sweep.learning(grid, args.seeds, _options(args, on_saved), pad=not args.no_pad)
    from mjx_mbrl.core.devices import is_primary

    if is_primary():
        result = {k: v for k, v in result.items() if k != "summary"}
        print(_dumps({"out": str(args.out), **result}))
        print((args.out / "table.md").read_text(), file=sys.stderr)
    return 0


def _baseline(args, on_saved=None) -> int:
    from mjx_mbrl.baselines import brax_train as baselines
    from mjx_mbrl.baselines.config import learners, split_sets
    from mjx_mbrl.core.config import preset

    sets, learner_sets = split_sets(args.set)
    cfg = preset(args.preset).override(sets + ([f"task.name={args.task}"] if args.task else [])).validate()
    hp = learners(args.preset, learner_sets).of(args.algo)
    out = args.out or Path(f"runs/baseline_{args.algo}")
    summary = baselines.run(cfg, hp, args.steps, args.seeds, _options(args, on_saved, out))
    print(_dumps({"out": str(out), **summary}))
    return 0


def _render(args) -> int:
    from mjx_mbrl.io.render import RenderError, render_saved

    rollout = args.rollout / "rollout_latest.npz" if args.rollout.is_dir() else args.rollout
    for p in [rollout] + ([args.compare] if args.compare else []):
        if not p.is_file():
            print(f"mjx-mbrl: no such rollout file: {p}", file=sys.stderr)
            return 2
    try:
        n = render_saved(rollout, args.out, args.seed, args.episode, args.compare, compare_seed=args.compare_seed)
    except (RenderError, ValueError, KeyError) as e:
        print(f"mjx-mbrl: {e}", file=sys.stderr)
        return 2
    print(_dumps({"out": str(args.out), "frames": n}))
    return 0


def _train(args, on_saved=None) -> int:
    from mjx_mbrl.core.config import preset
    from mjx_mbrl.run.runner import run

    if args.seeds < 1:
        print("mjx-mbrl: --seeds must be positive", file=sys.stderr)
        return 2
    cfg = preset(args.preset).override(args.set).validate()
    _check_fits(cfg, args.seeds)
    if not cfg.model.hidden:
        print("mjx-mbrl: model.hidden is empty: the dynamics model is linear (no hidden layer)", file=sys.stderr)
    if args.robot != "pybullet" and args.init_from is not None:
        print("mjx-mbrl: --init-from starts a --robot pybullet run from an MJX model", file=sys.stderr)
        return 2
    if args.init_from is None and (args.prior_episodes or args.init_run):
        print("mjx-mbrl: --init-run and --prior-episodes need --init-from RUN_DIR", file=sys.stderr)
        return 2
    if args.prior_episodes < 0:
        print("mjx-mbrl: --prior-episodes must be >= 0", file=sys.stderr)
        return 2
    if args.robot == "pybullet":
        from mjx_mbrl.robots import external, hostenv

        if args.seeds != 1:
            print("mjx-mbrl: --robot pybullet runs one seed", file=sys.stderr)
            return 2
        if args.distributed or args.coordinator:
            print("mjx-mbrl: --robot pybullet runs in one process", file=sys.stderr)
            return 2
        try:
            env = hostenv.PyBulletMinitaur(cfg)
        except (ImportError, ValueError) as e:
            print(f"mjx-mbrl: {e}", file=sys.stderr)
            return 2
        prior = None if args.init_from is None else external.load_prior(args.init_from, cfg, args.init_run,
                                                                        args.prior_episodes)
        rows = external.learn(cfg, env, _options(args, on_saved), prior)
    else:
        rows = run(cfg, args.seeds, _options(args, on_saved))
    from mjx_mbrl.core.devices import is_primary

    if not is_primary():
        return 0
    last = max(r["episode"] for r in rows)
    final = [r for r in rows if r["episode"] == last]
    print(_dumps({"out": str(args.out), "episodes": last + 1, "env_steps": max(r["env_steps"] for r in rows),
                      "last_episode": {k: [r[k] for r in final] for k in ("return", "mean_speed_const", "fell")},
                  # heading drift: the mean yaw rate at constant desired speed (deg/s), per seed
                  "heading_drift_deg_s": [r["mean_yaw_rate_const"] for r in final]}))
    return 0


def _drive(args) -> int:
    import jax

    from mjx_mbrl.robots import external, hostenv
    from mjx_mbrl.run.runner import load_run, trained_config

    cfg = trained_config(args.checkpoint, args.set)
    _check_fits(cfg, 1, episodes=1)
    _, rs, meta = load_run(args.checkpoint)
    if not 0 <= args.run < meta.runs:
        print(f"mjx-mbrl: --run {args.run}: the checkpoint holds runs 0..{meta.runs - 1}", file=sys.stderr)
        return 2
    try:
        env = hostenv.PyBulletMinitaur(cfg) if args.robot == "pybullet" else hostenv.MjxMinitaur(cfg)
    except (ImportError, ValueError) as e:
        print(f"mjx-mbrl: {e}", file=sys.stderr)
        return 2
    params = jax.tree.map(lambda x: x[args.run], rs.train.best)
    print(_dumps(external.drive(cfg, env, params, not args.virtual, args.seed)))
    return 0


def _bench(args) -> int:
    if args.what == "case":
        return benchmarks.run(args, main)
    from mjx_mbrl.cli.bench import bench_step, bench_train, print_table
    from mjx_mbrl.core.config import preset

    cfg = preset(args.preset).override(args.set).validate()
    if args.what == "plan":
        if args.repeats < 1:
            print("mjx-mbrl: --repeats must be positive", file=sys.stderr)
            return 2
        from mjx_mbrl.cli.bench import bench_plan

        import dataclasses

        blocks = args.block or [cfg.cem.fused_block]
        runs = [(n, u, r, b) for r in args.rollout for b in (blocks if r != "xla" else blocks[:1])
                for u in args.unroll for n in args.seeds]
        for n, u, r, b in runs:
            c = dataclasses.replace(cfg.cem, unroll=u, rollout=r.split("-")[0], fused_block=b,
                                    fused_dtype="bfloat16" if r.endswith("-bf16") else cfg.cem.fused_dtype)
            row = bench_plan(cfg.replace(cem=c).validate(), n, args.repeats)
            print(_dumps(row) if args.json else
                  f"{n} plan(s) of {row['iterations']}x{row['population']}x{row['horizon']} ({r}"
                  f"{'' if r == 'xla' else f', block {b}'}): median "
                  f"{row['median_ms']} ms (min {row['min_ms']}), {row['plan_over_chain']}x its MLP chain alone "
                  f"({row['chain_ms']} ms) on {row['device']} -> latency "
                  f"{row['latency_steps']} control steps of {row['control_dt_ms']} ms")
        return 0
    if args.what == "protocol":
        from mjx_mbrl.cli.bench import bench_protocol

        for n in args.seeds:
            print(_dumps(bench_protocol(cfg, n, args.dir, not args.no_compile_ahead)), flush=True)
        return 0
    if args.what == "checkpoint":
        from mjx_mbrl.cli.bench import bench_checkpoint

        if not args.step_s >= 0:
            print("mjx-mbrl: --step-s must be >= 0", file=sys.stderr)
            return 2
        for n in args.seeds:
            row = bench_checkpoint(cfg, n, args.dir, step_s=args.step_s)
            print(_dumps(row) if args.json else
                  f"{n} run(s), {row['mbytes']} MiB: save {row['save_s']} s, restore {row['restore_s']} s; "
                  f"checksums {row['checksum_s']} s each way ({100 * row['checksum_share_of_save']:.0f}% of a "
                  f"save, {100 * row['checksum_share_of_restore']:.0f}% of a restore); host loop I/O a step "
                  f"{row['loop_io_inline_s']} s saving in line, {row['loop_io_background_s']} s in the background "
                  f"({row['mbytes_written_per_step']} MiB written a step; the step's rollout archive "
                  f"{row['rollout_archive_s']} s of it) on {row['device']}")
        return 0
    if args.what == "train":
        if min(args.updates, args.epochs, args.repeats) < 1:
            print("mjx-mbrl: --updates, --epochs and --repeats must be positive", file=sys.stderr)
            return 2
        import dataclasses

        variants = [{"multi_step": n, "batch_size": b, "train_dtype": d, "loss_unroll": u, "loss_rollout": r}
                    for n in args.multi_step for b in args.batch for d in args.dtype for u in args.unroll
                    for r in (args.loss_rollout or [cfg.model.loss_rollout])]
        for v in variants:  # each variant's model section checked before anything compiles
            cfg.replace(model=dataclasses.replace(cfg.model, **v)).validate()
        for i, seeds in enumerate(args.seeds):
            trace = args.trace / f"seeds{seeds}" if args.trace is not None and i == 0 else None
            for row in bench_train(cfg, variants, seeds, args.updates, args.epochs, args.repeats, trace):
                print(_dumps(row) if args.json else
                      f"{seeds} model(s), n={row['multi_step']} batch={row['batch']} {row['train_dtype']} "
                      f"unroll={row['loss_unroll']} {row['loss_rollout']}: {row['run_s']} s for {row['updates']} updates "
                      f"({row['updates_per_s']} updates/s, {row['windows_per_s']:,} windows/s, compile "
                      f"{row['compile_s']} s) on {row['device']}", flush=True)
        return 0
    if args.steps < 1:
        print("mjx-mbrl: --steps must be positive", file=sys.stderr)
        return 2
    rows = []
    for impl in args.impl or [cfg.sim.impl]:
        c = cfg.override([f"sim.impl={impl}"]).validate()
        for n in args.envs:
            rows.append(bench_step(c, n, args.steps))
            if not args.json:
                print(f"  {impl} envs={n}: {rows[-1]['physics_steps_per_s']:,} physics steps/s", file=sys.stderr)
    print_table(rows, args.json)
    return 0


def _demo(args) -> int:
    from mjx_mbrl.cli.demo import run_demo

    summary = run_demo(args.preset, args.out, args.seconds, args.seed, video=not args.no_video)
    print(_dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
