"""The command line: outputs of `demo` and `bench step` (in-process: they share this process's
compiled physics), and the one-line message when no GL context can be made (a fresh process)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import pytest

from mjx_mbrl.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent


def _cli(*args, env=None):
    full_env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.run([sys.executable, "-m", "mjx_mbrl.cli", *args], capture_output=True, text=True,
                          env=full_env, cwd=ROOT, timeout=600)


def test_demo_steps_in_place_on_video(tmp_path, capsys):
    """The open-loop TG (Fig. 3b) steps in place without falling: the base drifts under 5 cm in
    0.3 s; the video runs at real-time speed and shows the legs moving (its frames change)."""
    import numpy as np

    assert cli.main(["demo", "--out", str(tmp_path), "--seconds", "0.3"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == 50 and summary["fell"] is False and summary["base_xy_drift"] < 0.05
    assert (tmp_path / "tg_gait.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "tg_gait.mp4"))
    # real-time speed: 0.3 s of simulation at ~30 frames per second
    assert abs(secs - 0.3) < 0.05 and frames >= 8
    # as a notebook reads it: mediapy through the system's ffmpeg (scripts/setup.sh installs it)
    import mediapy

    images = mediapy.read_video(str(tmp_path / "tg_gait.mp4")).astype(int)
    assert len(images) == frames and np.abs(images[-1] - images[0]).mean() > 1.0


def test_demo_without_gl_says_how_in_one_line(tmp_path):
    # libglvnd finds no EGL vendor library: no GL context can be made
    r = _cli("demo", "--out", str(tmp_path), "--seconds", "0.3",  # as above: compiled graphs cached
             env={"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent.json"})
    assert r.returncode == 0
    assert "Traceback" not in r.stderr
    lines = [l for l in r.stderr.splitlines() if "OpenGL" in l]
    assert len(lines) == 1 and "MUJOCO_GL=egl" in lines[0]
    assert (tmp_path / "tg_gait.png").exists() and not (tmp_path / "tg_gait.mp4").exists()


def test_bench_step_counts_the_mjcfs_physics_steps(capsys):
    """(Not timed.) physics steps/s counts envs x control steps x the substeps the MJCF's own
    timestep gives per 6 ms control step (C MuJoCo reads the file)."""
    import mujoco

    from mjx_mbrl.core.config import Config

    # 30 steps (one compiled scan, whatever its length): a run of ~50 ms, so that run_s's rounding to
    # 0.1 ms stays far inside the 1 % below (with 3 steps the run took ~5 ms and the rounding alone
    # could reach 1 %)
    assert cli.main(["bench", "step", "--envs", "2", "--steps", "30", "--json"]) == 0
    (row,) = [json.loads(l) for l in capsys.readouterr().out.splitlines()]
    rc = Config.paper().robot
    substeps = round(rc.control_dt / mujoco.MjModel.from_xml_path(rc.xml_path).opt.timestep)
    assert (row["envs"], row["control_steps"], row["substeps"]) == (2, 30, substeps) and substeps > 1
    assert row["physics_steps_per_s"] == pytest.approx(2 * 30 * substeps / row["run_s"], rel=0.01)


def test_bench_train_plan_and_checkpoint_measure_what_was_asked(smoke_run, tmp_path, capsys):
    """(Not timed.) Each bench verb reports the sizes it was asked for: the preset's and --set's
    planner and model, the --multi-step, --batch, --seeds, --dtype and --loss-rollout asked, each --rollout in order;
    `bench checkpoint` saves a state of the size a real 2-seed smoke checkpoint restores to, and
    removes its scratch folder."""
    import jax

    from mjx_mbrl.core.config import Config
    from mjx_mbrl.run import runner

    smoke = Config.smoke()

    def rows(argv):
        assert cli.main(["bench", *argv, "--preset", "smoke", "--json"]) == 0
        return [json.loads(l) for l in capsys.readouterr().out.splitlines()]

    got = rows(["plan", "--seeds", "3", "--repeats", "2", "--rollout", "xla,fused-bf16", "--set", "cem.horizon=16"])
    assert [(r["seeds"], r["rollout"], r["fused_dtype"]) for r in got] == [(3, "xla", "float32"), (3, "fused", "bfloat16")]
    assert all(r["chain_ms"] > 0 for r in got)  # the MLP chain timed beside each plan
    assert {(r["iterations"], r["population"], r["horizon"]) for r in got} == {
        (smoke.cem.iterations, smoke.cem.population, 16)}
    got = rows(["train", "--multi-step", "2", "--batch", "8", "--updates", "2", "--epochs", "2", "--seeds", "2",
                "--dtype", "float32,bfloat16", "--loss-rollout", "carried", "--repeats", "1"])
    assert [(r["seeds"], r["multi_step"], r["batch"], r["updates"], r["train_dtype"], tuple(r["hidden"]),
             r["loss_rollout"]) for r in got] == [(2, 2, 8, 4, d, smoke.model.hidden, "carried") for d in ("float32", "bfloat16")]
    scratch = tmp_path / "scratch"
    (row,) = rows(["checkpoint", "--seeds", "2", "--dir", str(scratch), "--step-s", "0.1"])
    _, rs, _ = runner.load_run(smoke_run[0])
    assert row["mbytes"] == round(sum(x.nbytes for x in jax.tree.leaves(rs)) / 2**20, 1) and not scratch.exists()


def test_compiles_counts_each_xla_compilation():
    """bench protocol's compile record: a function jitted and called at two shapes (and again at
    the first) is compiled exactly twice, and is the one named as compiled more than once."""
    import jax
    import jax.numpy as jnp

    from mjx_mbrl.cli.bench import compile_summary, compiles

    def doubled_for_the_compile_test(x):
        return 2 * x

    f = jax.jit(doubled_for_the_compile_test)
    a, b = jnp.ones(3), jnp.ones(4)
    with compiles() as seen:
        f(a), f(a), f(b)
    row = compile_summary(seen)
    assert row["more_than_once"] == {"jit(doubled_for_the_compile_test)": 2} and row["count"] == 2


# a list flag of a bench command -> the row field that reports it
_ASKED = {"--envs": "envs", "--steps": "control_steps", "--seeds": "seeds", "--multi-step": "multi_step",
          "--batch": "batch"}


def test_every_benchmark_case_runs_at_smoke_size(smoke_run, tmp_path, capsys):
    """The suite that benchmarks/gpu.sh drives cannot break unnoticed: every case's commands at
    their reported sizes still parse with the real parser and their presets and --set fields still
    validate, and every case runs at its smallest size through `bench case --smoke` (a smoke command
    shared by several cases runs once), each row of the kind its commands are and of the sizes asked;
    the protocol's last episode is the smoke `train` run's (same config, keys and steps)."""
    from mjx_mbrl.cli import benchmarks
    from mjx_mbrl.core.config import preset

    parser = cli.build_parser()
    for case in benchmarks.CASES:
        kinds = {a[1] for a in benchmarks.commands(case, False, tmp_path)}
        for argv in benchmarks.commands(case, False, tmp_path) + benchmarks.commands(case, True, tmp_path):
            args = parser.parse_args(argv)  # exits (fails the test) on a renamed flag or a bad value
            assert args.verb == "bench" and args.what in kinds
            cfg = preset(args.preset).override(args.set)  # every field named exists
            if cfg.sim.impl == "warp":  # refused where warp-lang is absent (CPU CI); the rest still checked
                cfg = cfg.override(["sim.impl=jax"])
            cfg.validate()
    _, train_rows = smoke_run
    last = [r for r in train_rows if r["episode"] == train_rows[-1]["episode"]]
    ran = set()
    for case in benchmarks.CASES:
        (argv,) = benchmarks.commands(case, True, tmp_path)
        if tuple(argv) in ran:
            continue
        ran.add(tuple(argv))
        assert cli.main(["bench", "case", case.name, "--smoke", "--dir", str(tmp_path)]) == 0, case.name
        rows = [json.loads(l) for l in capsys.readouterr().out.splitlines()]
        assert rows and {r["bench"] for r in rows} == {argv[1]}, case.name
        for flag, field in _ASKED.items():
            if flag in argv:
                asked = {int(v) for v in argv[argv.index(flag) + 1].split(",")}
                assert {r[field] for r in rows} == asked, (case.name, flag)
        if argv[1] == "protocol":
            assert rows[0]["last_episode"] == {"speed": [r["mean_speed_const"] for r in last],
                                               "fell": [r["fell"] for r in last]}
    assert not any(tmp_path.iterdir())  # the scratch folders are removed


def _flag_definitions(tree) -> list[tuple[int, str]]:
    """(line, flag) of every add_argument call in `tree` that defines a flag of the shared table."""
    import ast

    from mjx_mbrl.cli import flags

    return [(n.lineno, n.args[0].value) for n in ast.walk(tree)
            if isinstance(n, ast.Call) and getattr(n.func, "attr", "") == "add_argument" and n.args
            and isinstance(n.args[0], ast.Constant) and n.args[0].value in flags.FLAGS
            # a comma-separated list of counts (bench's --seeds) is another flag under the same name
            and not any(k.arg == "type" and ast.unparse(k.value) == "int_list" for k in n.keywords)]


def test_shared_flags_are_defined_once():
    """--seed, --out, --set, --preset, ... are written once, in the table of cli/flags.py: no verb's
    parser adds one itself (a copy would drift in its type or action), and a change meant for a flag
    that was not added is refused."""
    import ast

    from mjx_mbrl.cli import flags

    planted = ast.parse('p.add_argument("--seed", type=int, default=0, help="x")\n'
                        'p.add_argument("--seeds", type=int_list, default=[1])')
    assert _flag_definitions(planted) == [(1, "--seed")]
    copies = {p.name: _flag_definitions(ast.parse(p.read_text())) for p in (ROOT / "mjx_mbrl" / "cli").glob("*.py")}
    assert {name: c for name, c in copies.items() if c} == {}
    import argparse

    with pytest.raises(TypeError, match="seed"):
        flags.add(argparse.ArgumentParser(), "--out", seed="a typo'd help")
