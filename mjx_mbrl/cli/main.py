"""Command line: `mjx-mbrl demo | train | zero-shot | drive | baseline | sweep | render | bench |
reproduce`; the parser is in cli/parser.py, the bench verb in cli/benchverb.py."""

from __future__ import annotations

import sys
from pathlib import Path

from mjx_mbrl.cli import reproduce
from mjx_mbrl.cli.parser import build_parser
from mjx_mbrl.core.config import ConfigError
from mjx_mbrl.io.checkpoint import CheckpointError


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
        verbs = {"demo": _demo, "train": _train, "zero-shot": _zero_shot, "render": _render, "sweep": _sweep,
                 "baseline": _baseline, "bench": _bench, "drive": _drive,
                 "reproduce": lambda args, _: reproduce.run(args, main, build_parser())}
        return verbs[args.verb](args, on_saved)
    except ConfigError as e:
        print(f"mjx-mbrl: config error: {e}", file=sys.stderr)
        return 2
    except CheckpointError as e:
        print(f"mjx-mbrl: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a full disk, a folder gone read-only: what was saved before stays intact
        print(f"mjx-mbrl: {e.strerror or e}{f': {e.filename}' if e.filename else ''}", file=sys.stderr)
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


def _zero_shot(args, on_saved=None) -> int:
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


def _render(args, on_saved=None) -> int:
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
    from mjx_mbrl.sim.robot import physics_impl

    last = max(r["episode"] for r in rows)
    final = [r for r in rows if r["episode"] == last]
    physics = "pybullet" if args.robot == "pybullet" else physics_impl(cfg.sim, worlds=args.seeds)  # as the runner's
    print(_dumps({"out": str(args.out), "physics": physics, "episodes": last + 1, "env_steps": max(r["env_steps"] for r in rows),
                      "last_episode": {k: [r[k] for r in final] for k in ("return", "mean_speed_const", "fell")},
                  # heading drift: the mean yaw rate at constant desired speed (deg/s), per seed
                  "heading_drift_deg_s": [r["mean_yaw_rate_const"] for r in final]}))
    return 0


def _drive(args, on_saved=None) -> int:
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


def _bench(args, on_saved=None) -> int:
    from mjx_mbrl.cli import benchverb

    return benchverb.run(args, main, _dumps)


def _demo(args, on_saved=None) -> int:
    from mjx_mbrl.cli.demo import run_demo

    summary = run_demo(args.preset, args.out, args.seconds, args.seed, video=not args.no_video)
    print(_dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
