"""Damage a checkpoint step on purpose (for the tests of the loaders' fallback to the newest intact step)."""

import shutil
from pathlib import Path


def largest(step_dir: Path) -> Path:
    """The step's largest array file."""
    return max((f for f in (step_dir / "state").rglob("*") if f.is_file()), key=lambda f: f.stat().st_size)


def truncate(step_dir: Path) -> None:
    f = largest(step_dir)
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


def copy_with_newest_truncated(run: Path, to: Path) -> Path:
    """A copy of run's checkpoints with its newest step's largest file cut in half."""
    shutil.copytree(run / "checkpoints", to / "checkpoints")
    truncate(max((p for p in (to / "checkpoints").iterdir() if p.name.isdigit()), key=lambda p: int(p.name)))
    return to
