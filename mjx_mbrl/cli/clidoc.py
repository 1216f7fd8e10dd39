"""docs/CLI.md from the argument parser itself: every verb's (and bench's subverbs') `--help`, so
the reference cannot drift from what the command line takes."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

WIDTH = "100"  # argparse wraps to the terminal's width: fixed, so the file is the same everywhere


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def render(parser: argparse.ArgumentParser) -> str:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH
    try:
        out = ["# Command line", "",
               "Generated from the argument parser by `mjx-mbrl reproduce --report`; `mjx-mbrl VERB --help` prints the",
               "same.", "", "```", parser.format_help().rstrip(), "```"]
        for name, sub in _subparsers(parser).items():
            out += ["", f"## {sub.prog}", "", "```", sub.format_help().rstrip(), "```"]
            for name2, sub2 in _subparsers(sub).items():
                out += ["", f"### {sub2.prog}", "", "```", sub2.format_help().rstrip(), "```"]
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(out) + "\n"


def write(docs: Path, parser: argparse.ArgumentParser) -> Path:
    path = Path(docs) / "CLI.md"
    path.write_text(render(parser))
    return path
