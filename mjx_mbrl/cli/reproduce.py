"""`mjx-mbrl reproduce NAME|all`: a claim's runs through the existing verbs (each its own host
loop: progress, one writer per folder, resumable), then DIR/NAME/summary.json, its figure and its
section of the report; `--report` rebuilds docs/RESULTS.md and docs/BENCHMARKS.md from the committed
summaries."""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import os
import shlex
import shutil
import sys
from pathlib import Path
from typing import Callable

from mjx_mbrl import experiments
from mjx_mbrl.cli import benchmarks, clidoc
from mjx_mbrl.cli.flags import add, output
from mjx_mbrl.experiments import report, spec
from mjx_mbrl.io import results


def add_args(sub) -> None:
    r = sub.add_parser(
        "reproduce", help="rerun a claim of the paper and summarise it",
        description="Run a claim's runs (train / sweep / baseline / zero-shot / drive) at a scale, then write "
                    "DIR/NAME/summary.json, its figure and its report section. Claims: "
                    + ", ".join(experiments.MODULES) + ". --report rebuilds docs/RESULTS.md from docs/results/*/summary.json and docs/BENCHMARKS.md "
                    "from docs/results/benchmarks/*.json, docs/CLI.md from this parser and README.md's table of claims.")
    r.add_argument("name", nargs="?", help="a claim's name, or all")
    r.add_argument("--scale", choices=spec.SCALES, default="laptop",
                   help="smoke (seconds, tests), laptop (a 2-core CPU) or paper (a GPU); default: laptop")
    add(r, "--seeds", "--out", "--resume", "--dry-run",
        seeds=dict(default=None, help="seeds per run (default: the claim's for the scale)"),
        out=dict(output("runs/reproduce"), type=Path), resume="continue killed runs; finished ones are kept")
    r.add_argument("--report", action="store_true", help="rebuild DOCS/RESULTS.md, DOCS/BENCHMARKS.md, DOCS/CLI.md and the README's claims table")
    r.add_argument("--docs", type=Path, default=Path("docs"), help="the docs folder for --report (default: docs)")


def hardware() -> str:
    import jax

    d = jax.devices()[0]
    return d.device_kind if d.platform != "cpu" else f"{os.cpu_count()}-core CPU"


def _done(folder: Path) -> bool:
    """A finished run: its summary (zero-shot, sweep, baseline) or the drive's record exists."""
    return (folder / "summary.json").exists() or (folder / "drive.json").exists()


def run_one(run: spec.Run, argv: list[str], out: Path, entry: Callable[[list[str]], int]) -> int:
    """One run of a claim; a drive prints its record and writes nothing, so it is kept here as
    OUT/FOLDER/drive.json (its last printed line) for the claim's summary."""
    if run.verb != "drive":
        return entry(argv)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = entry(argv)
    text = buf.getvalue()
    sys.stdout.write(text)
    if not rc:
        (out / run.folder).mkdir(parents=True, exist_ok=True)
        results.write_text(out / run.folder / "drive.json", text.strip().splitlines()[-1] + "\n")
    return rc


def commands(claim: spec.Claim, scale: str, out: Path, seeds: int | None, resume: bool) -> list[tuple[spec.Run, list[str]]]:
    k = seeds if seeds is not None else claim.seeds[scale]
    return [(r, r.argv(out, k, resume and (out / r.folder).exists())) for r in claim.runs[scale]]


def run(args, entry: Callable[[list[str]], int], parser=None) -> int:
    """`entry` runs one command line (argv without the program name) and returns its exit status,
    `parser` is the CLI's argument parser (for docs/CLI.md): both the CLI's own, passed in by the CLI
    so that this verb does not import its caller."""
    if args.report:
        print(report.write(args.docs))
        print(benchmarks.write(args.docs))
        if parser is not None:
            print(clidoc.write(args.docs, parser))
        readme = Path(args.docs).resolve().parent / "README.md"
        if readme.exists() and report.README_BEGIN in readme.read_text():
            print(report.update_readme(readme, args.docs))
        return 0
    cs = experiments.claims()
    if args.name is None or (args.name != "all" and args.name not in cs):
        print(f"mjx-mbrl: reproduce: name a claim ({', '.join(cs)}) or all", file=sys.stderr)
        return 2
    names = list(cs) if args.name == "all" else [args.name]
    for name in names:
        claim, out = cs[name], args.out / name
        if args.scale not in claim.runs:
            print(f"{name}: no runs at scale {args.scale} (scales: {', '.join(claim.runs)})")
            continue
        cmds = commands(claim, args.scale, out, args.seeds, args.resume)
        for r, argv in cmds:
            line = "mjx-mbrl " + shlex.join(argv)
            if args.dry_run:
                print(line)
                continue
            if args.resume and r.verb in ("zero-shot", "drive") and _done(out / r.folder):
                continue
            print(f"{name}: {line}", file=sys.stderr)
            rc = run_one(r, argv, out, entry)
            if rc:
                return rc
        if args.dry_run or claim.summarize is None:
            continue
        seeds = args.seeds if args.seeds is not None else claim.seeds[args.scale]
        m = claim.measure(out, args.scale, hardware(), datetime.date.today().isoformat(), seeds,
                          # the commands that rerun it (a resumed run records them without --resume)
                          "; ".join("mjx-mbrl " + shlex.join(a) for _, a in commands(claim, args.scale, out, args.seeds, False)))
        m["result"] = claim.ours(m["values"])
        summary = {"claim": name, "measurements": [m], "notes": [], "files": []}
        if m["files"]:
            shutil.copyfile(m["files"][0], out / "figure.png")
            summary["figure"] = f"{name}/figure.png"
        results.write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
        results.write_text(out / "report.md", "\n".join(report.section(claim, summary, results_link="..")) + "\n")
        print(f"{name}: {m['status']} ({m['result']}); {out / 'summary.json'}")
    return 0
