"""The benchmark suite: named cases over the `mjx-mbrl bench` verbs (each at the size its figures
are reported at, and at its smallest size, which the tests run on the CPU), and docs/BENCHMARKS.md
generated from the committed summaries in docs/results/benchmarks/*.json.

A summary file is one section of the report:
`{"section": TITLE, "order": N, "about": TEXT, "figures": [F, ...]}`, each figure F
`{"figure": WHAT, "value": NUMBER | [LOW, HIGH], "unit": TEXT, "goal": {"at_most" | "at_least": NUMBER}
| {"text": TEXT} | null, "hardware": TEXT, "date": "YYYY-MM-DD", "command": TEXT, "case": NAME | null,
"rows": PATH | null, "note": TEXT | null}`. A measured figure is one more entry in a section's
list; whether it meets its goal is computed here, never written. `value` is the figure as measured
(a range where the measurement gave one)."""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
from pathlib import Path
from typing import Callable

from mjx_mbrl.cli.flags import add


@dataclasses.dataclass(frozen=True)
class Case:
    """One benchmark: `mjx-mbrl COMMAND` for each of `commands` (the size the figures are reported
    at, for a GPU), and `smoke`, the same measurement at its smallest size. `{dir}` in a command is a
    scratch folder."""

    name: str
    what: str
    commands: tuple[str, ...]
    smoke: str


CASES = (
    Case("step", "MJX physics steps/s and compile time against the number of vmapped robots",
         ("bench step --preset paper --envs 1024,8192,32768 --steps 100 --json",),
         "bench step --preset smoke --envs 1 --steps 2 --json"),
    Case("step-warp", "a control step through MJX's JAX physics beside MuJoCo Warp's (needs warp-lang)",
         ("bench step --preset paper --envs 1,15,64,192,1024,8192 --steps 100 --impl jax,warp --json",),
         "bench step --preset smoke --envs 1 --steps 2 --impl jax --json"),
    Case("plan-xla", "one CEM plan and 15 / 192 plans vmapped, the XLA rollout (every preset's default)",
         ("bench plan --preset paper --seeds 1,15,192 --repeats 20 --rollout xla --json",),
         "bench plan --preset smoke --seeds 1 --repeats 1 --rollout xla --json"),
    Case("plan-fused", "the same through the fused rollout (a Pallas kernel on a GPU), float32 and bfloat16",
         ("bench plan --preset paper --seeds 1,15,192 --repeats 20 --rollout fused,fused-bf16 --block 16 --json",),
         "bench plan --preset smoke --seeds 1 --repeats 1 --rollout fused --json"),
    Case("plan-fused_sample", "the same with the sampling inside the kernel too, float32 and bfloat16",
         ("bench plan --preset paper --seeds 1,15,192 --repeats 20 --rollout fused_sample,fused_sample-bf16 "
          "--block 16 --json",),
         "bench plan --preset smoke --seeds 1 --repeats 1 --rollout fused_sample --json"),
    Case("plan-fused_plan", "the same with the whole plan in one kernel (a program a plan), float32 and bfloat16, "
         "16 samples a block (32 spill their registers, 64 exceed a program's shared memory)",
         ("bench plan --preset paper --seeds 1,15,192 --repeats 20 --rollout fused_plan,fused_plan-bf16 "
          "--block 16 --json",),
         "bench plan --preset smoke --seeds 1 --repeats 1 --rollout fused_plan --json"),
    Case("train", "a training phase of the multi-step loss, 64 and 5 models vmapped (2 of a round's 20 epochs)",
         ("bench train --preset paper --seeds 64,5 --epochs 2 --updates 100 --loss-rollout step,carried,fused --json",),
         "bench train --preset smoke --multi-step 2 --batch 8 --updates 1 --epochs 1 --repeats 1 --json"),
    Case("train-levers", "a training phase's update at 64 and 5 models: the loss recursion unrolled, and fewer "
         "updates of larger batches (the paper's 256 x 100 an epoch against 1024 x 25)",
         ("bench train --preset paper --seeds 64,5 --epochs 2 --updates 100 --unroll 1,4,20 --json",
          "bench train --preset paper --seeds 64,5 --epochs 2 --updates 25 --batch 1024 --json"),
         "bench train --preset smoke --multi-step 2 --batch 8 --updates 1 --epochs 1 --unroll 1,2 --repeats 1 --json"),
    Case("checkpoint", "checkpoint save / restore and the host loop's I/O a step, in line and in the background",
         ("bench checkpoint --preset paper --seeds 5,64 --step-s 10 --dir {dir}/checkpoint --json",),
         "bench checkpoint --preset smoke --seeds 1 --step-s 0 --dir {dir}/checkpoint --json"),
    Case("protocol", "the paper protocol at 5 seeds: every phase timed, compiles included",
         ("bench protocol --preset paper --seeds 5 --dir {dir}/protocol",),
         "bench protocol --preset smoke --seeds 2 --dir {dir}/protocol"),
    Case("protocol64", "the paper protocol at 64 seeds, the XLA planner and the fastest GPU options",
         ("bench protocol --preset paper --seeds 64 --dir {dir}/protocol",
          "bench protocol --preset paper --seeds 64 --set cem.rollout=fused_sample --set cem.fused_dtype=bfloat16 "
          "--set model.train_dtype=bfloat16 --dir {dir}/protocol"),
         "bench protocol --preset smoke --seeds 2 --dir {dir}/protocol"),
    Case("protocol-batch", "the paper protocol at 5 seeds, then with 4x larger batches and 4x fewer updates a round "
         "(the same windows a round), at the paper's learning rate and at twice it",
         ("bench protocol --preset paper --seeds 5 --dir {dir}/protocol",
          "bench protocol --preset paper --seeds 5 --set model.batch_size=1024 --set model.steps_per_epoch=25 "
          "--dir {dir}/protocol",
          "bench protocol --preset paper --seeds 5 --set model.batch_size=1024 --set model.steps_per_epoch=25 "
          "--set model.learning_rate=0.002 --dir {dir}/protocol"),
         "bench protocol --preset smoke --seeds 2 --set model.batch_size=32 --set model.steps_per_epoch=2 "
         "--dir {dir}/protocol"),
    Case("protocol-warp", "the paper protocol at 5 seeds through MJX's JAX physics, then MuJoCo Warp's",
         ("bench protocol --preset paper --seeds 5 --set sim.impl=jax --dir {dir}/protocol",
          "bench protocol --preset paper --seeds 5 --set sim.impl=warp --dir {dir}/protocol"),
         "bench protocol --preset smoke --seeds 2 --dir {dir}/protocol"),
)
BY_NAME = {c.name: c for c in CASES}


def add_args(bsub) -> None:
    """`bench case`, among the bench subverbs."""
    bc = bsub.add_parser(
        "case", help="run named benchmark cases (the suite benchmarks/gpu.sh drives)",
        description="Run benchmark cases by name, each one or more `mjx-mbrl bench` commands at the size "
                    "its figures in docs/BENCHMARKS.md are reported at (--smoke: at its smallest size, as "
                    "the tests run them on the CPU). Without a name, list the cases. Cases: "
                    + ", ".join(BY_NAME) + ".")
    bc.add_argument("names", nargs="*", metavar="CASE", help="case names (none: list them)")
    bc.add_argument("--smoke", action="store_true", help="each case at its smallest size")
    add(bc, "--dir", "--dry-run",
        dir=dict(default=Path("runs/bench"), help="scratch folder for the cases that write files (default: runs/bench)"))


def commands(case: Case, smoke: bool, scratch: Path) -> list[list[str]]:
    """The argv lists (after the program name) that run `case`."""
    return [shlex.split(c.replace("{dir}", str(scratch))) for c in ((case.smoke,) if smoke else case.commands)]


def run(args, entry: Callable[[list[str]], int]) -> int:
    """`entry` runs one command line and returns its exit status (the CLI's, passed in by it)."""
    unknown = [n for n in args.names if n not in BY_NAME]
    if unknown:
        print(f"mjx-mbrl: bench case: no case {', '.join(unknown)} (cases: {', '.join(BY_NAME)})", file=sys.stderr)
        return 2
    if not args.names:
        for c in CASES:
            print(f"{c.name}: {c.what}\n" + "".join(f"    mjx-mbrl {x}\n" for x in c.commands), end="")
        return 0
    for name in args.names:
        for argv in commands(BY_NAME[name], args.smoke, args.dir):
            line = "mjx-mbrl " + shlex.join(argv)
            if args.dry_run:
                print(line)
                continue
            print(f"case {name}: {line}", file=sys.stderr, flush=True)
            rc = entry(argv)
            if rc:
                return rc
    return 0


# ---- docs/BENCHMARKS.md

MET, MISSED = "met", "missed"


def status(fig: dict) -> str:
    """met / missed against a numeric goal (every end of a range must meet it), '' for none."""
    goal = fig.get("goal") or {}
    values = fig["value"] if isinstance(fig["value"], list) else [fig["value"]]
    if "at_most" in goal:
        return MET if all(v <= goal["at_most"] for v in values) else MISSED
    if "at_least" in goal:
        return MET if all(v >= goal["at_least"] for v in values) else MISSED
    return ""


def _number(v) -> str:
    return f"{v:,}" if isinstance(v, int) else f"{v:,.6g}" if abs(v) >= 1000 else f"{v:g}"


def value_text(fig: dict) -> str:
    v = fig["value"]
    text = "-".join(_number(x) for x in v) if isinstance(v, list) else _number(v)
    return f"{text} {fig['unit']}".strip()


def goal_text(fig: dict) -> str:
    goal = fig.get("goal") or {}
    if "at_most" in goal:
        return f"<= {_number(goal['at_most'])} {fig['unit']}".strip()
    if "at_least" in goal:
        return f">= {_number(goal['at_least'])} {fig['unit']}".strip()
    return goal.get("text", "")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def load(folder: Path) -> list[dict]:
    """The sections, in their order."""
    return sorted((json.loads(p.read_text()) for p in sorted(Path(folder).glob("*.json"))),
                  key=lambda s: (s["order"], s["section"]))


HEADER = """# Benchmarks

Generated by `mjx-mbrl reproduce --report` from `docs/results/benchmarks/*.json`; edit those, not
this file (a new measurement is a new entry in its section's file). Every figure is as measured,
with the command that measured it (C1, C2, ... under each table), the hardware and the date; the
status is computed from the figure and its goal. Nothing here is asserted in tests. The named
cases rerun them: `mjx-mbrl bench case` lists them, `mjx-mbrl bench case NAME` runs one, and on a
GPU host `bash benchmarks/gpu.sh CASE...` runs them after its one set-up (see its header).
"""


def render(sections: list[dict]) -> str:
    """One table per section (figure, ours, goal, status, hardware, date, the command's key), then
    its commands (with their case and rows files) once each, then the figures' notes."""
    out = [HEADER]
    for s in sections:
        out += [f"## {s['section']}", ""]
        if s.get("about"):
            out += [s["about"], ""]  # one line: one line of its summary's diff
        if not s["figures"]:
            out += ["No figures measured yet.", ""]
            continue
        out += ["| figure | ours | goal | status | hardware | date | command |",
                "| --- | ---: | ---: | --- | --- | --- | --- |"]
        cmds, notes = {}, []
        for f in s["figures"]:
            cmd = (f"`{f['command']}`" + (f" (case `{f['case']}`)" if f.get("case") else "")
                   + (f"; rows: `{f['rows']}`" if f.get("rows") else ""))
            key = cmds.setdefault(cmd, f"C{len(cmds) + 1}")
            name = f["figure"]
            if f.get("note"):
                notes.append(f["note"])
                name += f" [{len(notes)}]"
            out.append("| " + " | ".join(_cell(x) for x in (
                name, value_text(f), goal_text(f), status(f), f["hardware"], f["date"], key)) + " |")
        out.append("")
        out += [f"- {key}: {cmd}" for cmd, key in cmds.items()] + [""]
        # a note is one line (one line of its summary's diff); two spaces end a markdown line
        out += [f"[{k}] {n}" + ("  " if k < len(notes) else "") for k, n in enumerate(notes, 1)]
        out += [""] if notes else []
    return "\n".join(out).rstrip("\n") + "\n"


def write(docs: Path) -> Path:
    """Rebuild DOCS/BENCHMARKS.md from DOCS/results/benchmarks/*.json."""
    path = Path(docs) / "BENCHMARKS.md"
    path.write_text(render(load(Path(docs) / "results" / "benchmarks")))
    return path
