"""The command line's shared parts: argparse value types and one table of the flags that several
verbs take (--seed, --seeds, --out, --set, --preset, --resume, --no-video, --no-progress,
--tensorboard, --json, --dir, --dry-run), each added by name with the verb's own default or help text."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjx_mbrl.core.config import PRESETS


def int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def choice_list(*known: str):
    """An argparse type: a comma-separated list of some of `known`."""
    def parse(text: str) -> list[str]:
        values = [v for v in text.split(",") if v]
        if not values or any(v not in known for v in values):
            raise argparse.ArgumentTypeError(f"expected some of {','.join(known)}, got {text!r}")
        return values
    return parse


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def out_path(text: str) -> Path:
    """An argparse type: an output path, not empty (an empty one would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path names no folder; give one (e.g. runs/train)")
    return Path(text)


SET_METAVAR = "SECTION.FIELD=VALUE"
# flag -> its argparse keywords where a verb changes none of them
FLAGS = {
    "--seed": dict(type=int, default=0, help="base PRNG seed (default: 0)"),
    "--seeds": dict(type=int, default=1),
    "--out": dict(type=out_path),
    "--set": dict(action="append", default=[], metavar=SET_METAVAR,
                  help="override a config field (repeatable), as in train"),
    "--preset": dict(choices=sorted(PRESETS), default="paper", help="config preset (default: paper)"),
    "--resume": dict(action="store_true"),
    "--no-video": dict(action="store_true", help="skip the MP4 (no OpenGL needed)"),
    "--no-progress": dict(action="store_true", help="no progress bar"),
    "--tensorboard": dict(action="store_true",
                          help="also write the metrics rows as TensorBoard scalars (OUT/tensorboard/<run>/)"),
    "--json": dict(action="store_true"),
    "--dir": dict(type=Path),
    "--dry-run": dict(action="store_true", help="print the commands, run nothing"),
}


def add(p, *flags: str, **changes) -> None:
    """Add `flags` (FLAGS' names) to parser `p` in that order; `changes` by destination (out=,
    no_video=, ...): a string is the flag's help text, a dict replaces any of its keywords."""
    for flag in flags:
        change = changes.pop(flag.lstrip("-").replace("-", "_"), {})
        p.add_argument(flag, **{**FLAGS[flag], **({"help": change} if isinstance(change, str) else change)})
    if changes:
        raise TypeError(f"changes for flags not added: {', '.join(changes)}")


def output(default: str, what: str = "output folder") -> dict:
    """--out's keywords: its default and the help text that names it."""
    return dict(default=Path(default), help=f"{what} (default: {default})")
