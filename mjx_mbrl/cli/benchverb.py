"""`mjx-mbrl bench step | train | plan | checkpoint | protocol | case`: each subverb's flags and
its run (the measurements themselves are in cli/bench.py, the named cases in cli/benchmarks.py)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Callable

from mjx_mbrl.cli import benchmarks
from mjx_mbrl.cli.flags import add, choice_list, int_list
from mjx_mbrl.core.config import LOSS_ROLLOUTS, TRAIN_DTYPES, preset

ROLLOUTS = ("xla", "fused", "fused-bf16", "fused_sample", "fused_sample-bf16", "fused_plan", "fused_plan-bf16")


def add_args(sub) -> None:
    """Speed measurements."""
    b = sub.add_parser("bench", help="speed measurements", description=add_args.__doc__)
    bsub = b.add_subparsers(dest="what", required=True, metavar="WHAT")
    _step_args(bsub)
    _train_args(bsub)
    _plan_args(bsub)
    _checkpoint_args(bsub)
    _protocol_args(bsub)
    benchmarks.add_args(bsub)


def _step_args(bsub) -> None:
    """Time vmapped MJX control steps (nominal TG action) for each batch size."""
    bs = bsub.add_parser(
        "step", help="MJX physics steps/s and compile time vs number of envs",
        description=_step_args.__doc__)
    bs.add_argument("--envs", type=int_list, default=[1, 64, 1024],
                    help="comma-separated batch sizes (default: 1,64,1024)")
    bs.add_argument("--steps", type=int, default=100, help="control steps per timed run (default: 100)")
    bs.add_argument("--impl", type=lambda s: s.split(","), default=None, metavar="auto,jax,warp",
                    help="physics implementations to time side by side (default: the config's sim.impl)")
    add(bs, "--preset", "--set", "--json", json="print one JSON object per batch size")


def _train_args(bsub) -> None:
    """Time Adam updates of the multi-step loss on a buffer the size of the paper protocol (36 x
    1250 steps); the validation pass of each epoch is included."""
    bt = bsub.add_parser(
        "train", help="dynamics-model training throughput (windows/s)",
        description=_train_args.__doc__)
    bt.add_argument("--multi-step", type=int_list, default=[20], help="n values (default: 20)")
    bt.add_argument("--batch", type=int_list, default=[256], help="batch sizes (default: 256)")
    bt.add_argument("--updates", type=int, default=50, help="updates per epoch (default: 50)")
    bt.add_argument("--epochs", type=int, default=1,
                    help="epochs per timed phase, each with its validation pass (default: 1; the paper's "
                         "round: --epochs 20 --updates 100)")
    bt.add_argument("--seeds", type=int_list, default=[1], help="models trained vmapped, each on its own "
                    "buffer, as the learning loop does (default: 1)")
    bt.add_argument("--dtype", type=choice_list(*TRAIN_DTYPES), default=["float32"],
                    help="model.train_dtype values: float32, bfloat16 (default: float32)")
    bt.add_argument("--unroll", type=int_list, default=[1], help="model.loss_unroll values (default: 1)")
    bt.add_argument("--loss-rollout", type=choice_list(*LOSS_ROLLOUTS), default=None,
                    help=f"model.loss_rollout values: {', '.join(LOSS_ROLLOUTS)} (default: the preset's; "
                         "fused is meant for a GPU: elsewhere its kernels run interpreted, slowly)")
    bt.add_argument("--repeats", type=int, default=3, help="timed runs of each setting, interleaved (default: 3)")
    bt.add_argument("--trace", type=Path, default=None, metavar="DIR",
                    help="write a jax.profiler trace of the first setting at the first --seeds to DIR")
    add(bt, "--preset", "--set", "--json", json="print one JSON object per setting")


def _plan_args(bsub) -> None:
    """Median wall time of one CEM plan through the learned model at the preset's sizes (paper:
    5 iterations x 400 samples x 75 steps, MLP 256 tanh), alone and vmapped over seeds, with the
    latency in control steps it implies, so that mpc.latency can be set from a measured number."""
    bp = bsub.add_parser(
        "plan", help="wall time of one CEM plan and the latency it implies",
        description=_plan_args.__doc__)
    bp.add_argument("--seeds", type=int_list, default=[1, 128], help="vmapped plans (default: 1,128)")
    bp.add_argument("--repeats", type=int, default=30, help="timed runs (default: 30)")
    add(bp, "--preset", "--set")
    bp.add_argument("--unroll", type=int_list, default=[1], help="scan unroll values to try (default: 1)")
    bp.add_argument("--rollout", type=choice_list(*ROLLOUTS), default=["xla", "fused"],
                    help="planner rollouts to time side by side: xla, fused, fused_sample (the sampling in the "
                         "kernel too), fused_plan (the whole plan in one kernel), -bf16 (with bfloat16 products) "
                         "(default: xla,fused)")
    bp.add_argument("--block", type=int_list, default=None,
                    help="samples per kernel program to try for the fused rollouts (default: cem.fused_block)")
    add(bp, "--json", json="print one JSON object per setting")


def _checkpoint_args(bsub) -> None:
    """Save and restore a run state of the preset's sizes (random values) through orbax, and
    time the SHA-256 checksums that each save writes and each restore verifies; then the host
    loop's I/O between steps of --step-s seconds over that state, saving in line and in the
    background."""
    bc = bsub.add_parser(
        "checkpoint", help="checkpoint save/restore time and what the checksums cost",
        description=_checkpoint_args.__doc__)
    bc.add_argument("--seeds", type=int_list, default=[1, 5], help="runs in the state (default: 1,5)")
    add(bc, "--preset", "--set", "--dir", dir=dict(default=Path("bench_checkpoint"),
                                                   help="scratch folder, removed afterwards (default: ./bench_checkpoint)"))
    bc.add_argument("--step-s", type=float, default=1.0, metavar="S",
                    help="length of each host-loop step (s) the saves may overlap (default: 1)")
    add(bc, "--json", json="print one JSON object per seed count")


def _protocol_args(bsub) -> None:
    """Run the whole learning protocol of the preset (as `train` does, without its files) for
    each seed count, timing every phase device-synchronised (a phase kind's first call includes
    its compile) and the host I/O after it (checkpoint, rollout archive, metrics); then split a
    collect phase into planning and simulation, each measured alone at the same batch."""
    bpr = bsub.add_parser(
        "protocol", help="where the time of a learning run goes (compile, phases, host I/O, planning)",
        description=_protocol_args.__doc__)
    bpr.add_argument("--seeds", type=int_list, default=[5], help="seed counts (default: 5)")
    add(bpr, "--preset", "--set")
    bpr.add_argument("--no-compile-ahead", action="store_true",
                     help="compile each phase at its first call, not during exploration")
    add(bpr, "--dir", dir=dict(default=Path("bench_protocol"),
                               help="scratch folder, removed afterwards (default: ./bench_protocol)"))


def run(args, entry: Callable[[list[str]], int], dumps: Callable) -> int:
    """`entry` runs one command line (for `bench case`), `dumps` writes a row as JSON: both the
    CLI's, passed in by it."""
    if args.what == "case":
        return benchmarks.run(args, entry)
    cfg = preset(args.preset).override(args.set).validate()
    return {"plan": _plan, "protocol": _protocol, "checkpoint": _checkpoint, "train": _train,
            "step": _step}[args.what](cfg, args, dumps)


def _refuse(message: str) -> int:
    print(f"mjx-mbrl: {message}", file=sys.stderr)
    return 2


def _plan(cfg, args, dumps) -> int:
    from mjx_mbrl.cli.bench import bench_plan

    if args.repeats < 1:
        return _refuse("--repeats must be positive")
    blocks = args.block or [cfg.cem.fused_block]
    runs = [(n, u, r, b) for r in args.rollout for b in (blocks if r != "xla" else blocks[:1])
            for u in args.unroll for n in args.seeds]
    for n, u, r, b in runs:
        c = dataclasses.replace(cfg.cem, unroll=u, rollout=r.split("-")[0], fused_block=b,
                                fused_dtype="bfloat16" if r.endswith("-bf16") else cfg.cem.fused_dtype)
        row = bench_plan(cfg.replace(cem=c).validate(), n, args.repeats)
        print(dumps(row) if args.json else
              f"{n} plan(s) of {row['iterations']}x{row['population']}x{row['horizon']} ({r}"
              f"{'' if r == 'xla' else f', block {b}'}): median "
              f"{row['median_ms']} ms (min {row['min_ms']}), {row['plan_over_chain']}x its MLP chain alone "
              f"({row['chain_ms']} ms) on {row['device']} -> latency "
              f"{row['latency_steps']} control steps of {row['control_dt_ms']} ms")
    return 0


def _protocol(cfg, args, dumps) -> int:
    from mjx_mbrl.cli.bench import bench_protocol

    for n in args.seeds:
        print(dumps(bench_protocol(cfg, n, args.dir, not args.no_compile_ahead)), flush=True)
    return 0


def _checkpoint(cfg, args, dumps) -> int:
    from mjx_mbrl.cli.bench import bench_checkpoint

    if not args.step_s >= 0:
        return _refuse("--step-s must be >= 0")
    for n in args.seeds:
        row = bench_checkpoint(cfg, n, args.dir, step_s=args.step_s)
        print(dumps(row) if args.json else
              f"{n} run(s), {row['mbytes']} MiB: save {row['save_s']} s, restore {row['restore_s']} s; "
              f"checksums {row['checksum_s']} s each way ({100 * row['checksum_share_of_save']:.0f}% of a "
              f"save, {100 * row['checksum_share_of_restore']:.0f}% of a restore); host loop I/O a step "
              f"{row['loop_io_inline_s']} s saving in line, {row['loop_io_background_s']} s in the background "
              f"({row['mbytes_written_per_step']} MiB written a step; the step's rollout archive "
              f"{row['rollout_archive_s']} s of it) on {row['device']}")
    return 0


def _train(cfg, args, dumps) -> int:
    from mjx_mbrl.cli.bench import bench_train

    if min(args.updates, args.epochs, args.repeats) < 1:
        return _refuse("--updates, --epochs and --repeats must be positive")
    variants = [{"multi_step": n, "batch_size": b, "train_dtype": d, "loss_unroll": u, "loss_rollout": r,
                 "epochs": args.epochs, "steps_per_epoch": args.updates}
                for n in args.multi_step for b in args.batch for d in args.dtype for u in args.unroll
                for r in (args.loss_rollout or [cfg.model.loss_rollout])]
    for v in variants:  # each variant's model section checked before anything compiles
        cfg.replace(model=dataclasses.replace(cfg.model, **v)).validate()
    for i, seeds in enumerate(args.seeds):
        trace = args.trace / f"seeds{seeds}" if args.trace is not None and i == 0 else None
        for row in bench_train(cfg, variants, seeds, args.repeats, trace):
            print(dumps(row) if args.json else
                  f"{seeds} model(s), n={row['multi_step']} batch={row['batch']} {row['train_dtype']} "
                  f"unroll={row['loss_unroll']} {row['loss_rollout']}: {row['run_s']} s for {row['updates']} updates "
                  f"({row['updates_per_s']} updates/s, {row['windows_per_s']:,} windows/s, compile "
                  f"{row['compile_s']} s) on {row['device']}", flush=True)
    return 0


def _step(cfg, args, dumps) -> int:
    from mjx_mbrl.cli.bench import bench_step, print_table

    if args.steps < 1:
        return _refuse("--steps must be positive")
    rows = []
    for impl in args.impl or [cfg.sim.impl]:
        c = cfg.override([f"sim.impl={impl}"]).validate()
        for n in args.envs:
            rows.append(bench_step(c, n, args.steps))
            if not args.json:
                print(f"  {rows[-1]['impl']} envs={n}: {rows[-1]['physics_steps_per_s']:,} physics steps/s", file=sys.stderr)
    print_table(rows, args.json)
    return 0
