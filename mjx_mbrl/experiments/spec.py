"""A claim of the paper as data: what it says, the runs that test it at each scale, how a run
folder becomes a summary, and the status that summary earns against a stated criterion.

A summary (`DIR/NAME/summary.json`, committed as `docs/results/NAME/summary.json`) is
`{"claim": NAME, "measurements": [M, ...], "notes": [str, ...]}`, each measurement M
`{"label", "scale", "hardware", "date", "seeds", "command", "values": {...}, "table": {"columns":
[...], "rows": [[...]]}, "files": [...], "primary": bool}`. The claim's `status(values)` reads the
primary measurement's values alone, so the report's status column is computed, never written."""

from __future__ import annotations

import dataclasses
import json
import statistics
from pathlib import Path
from typing import Callable

HOLDS, IN_KIND, NOT_REPRODUCED = "holds", "holds in kind", "not reproduced"
STATUSES = (HOLDS, IN_KIND, NOT_REPRODUCED)
SCALES = ("smoke", "laptop", "paper")


@dataclasses.dataclass(frozen=True)
class Run:
    """One verb of the CLI: `mjx-mbrl VERB ARGS... --out DIR/NAME/FOLDER`."""

    folder: str
    verb: str
    args: tuple[str, ...] = ()
    seeds: bool = True  # takes --seeds K
    after: str | None = None  # a folder of this claim whose checkpoint it reads (--checkpoint)

    def argv(self, out: Path, seeds: int | None = None, resume: bool = False) -> list[str]:
        a = [self.verb, *(x.replace("{out}", str(out)) for x in self.args)]
        if self.after is not None:
            a += ["--checkpoint", str(out / self.after)]
        if self.seeds and seeds is not None:
            a += ["--seeds", str(seeds)]
        a += ["--out", str(out / self.folder)] if self.verb != "drive" else []  # drive prints (reproduce keeps it)
        a += ["--no-progress"] if self.verb in ("train", "sweep", "baseline") else []
        a += ["--no-video"] if self.verb in ("train", "zero-shot", "baseline") else []
        return a + (["--resume"] if resume and self.verb in ("train", "sweep", "baseline") else [])


@dataclasses.dataclass(frozen=True)
class Claim:
    name: str
    title: str
    paper: str  # the figure or table and what it shows, with the paper's value
    criterion: str  # in words; `status` computes it
    runs: dict[str, tuple[Run, ...]]  # scale -> runs, in order
    seeds: dict[str, int]  # scale -> default seeds
    status: Callable[[dict], str]  # primary measurement's values -> one of STATUSES
    ours: Callable[[dict], str]  # primary measurement's values -> the table's "ours" cell
    summarize: Callable[[Path], dict] | None = None  # run folder -> measurement values
    figure: Callable[[Path], Path | None] | None = None  # run folder -> the figure it wrote
    in_paper: bool = True  # False: a figure of this project's own (a goal the paper does not state)

    def measure(self, folder: Path, scale: str, hardware: str, date: str, seeds: int, command: str) -> dict:
        """The measurement of a `reproduce` run: its values from `summarize(folder)`."""
        values = self.summarize(folder) if self.summarize else {}
        fig = self.figure(folder) if self.figure else None
        return {"label": f"reproduce --scale {scale}", "scale": scale, "hardware": hardware, "date": date,
                "seeds": seeds, "command": command, "values": values, "primary": True,
                "files": [str(fig)] if fig else [], "status": self.status(values)}


def primary(summary: dict) -> dict:
    """The measurement the status and the table read: the one marked primary, else the first."""
    ms = summary["measurements"]
    return next((m for m in ms if m.get("primary")), ms[0])


def load(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def median(xs) -> float:
    return statistics.median(xs)


def spread(xs, digits=3) -> str:
    """'median (min-max)' of a per-seed list."""
    f = lambda v: f"{v:.{digits}f}"
    return f"{f(median(xs))} ({f(min(xs))} to {f(max(xs))})" if len(xs) > 1 else f(xs[0])


def rows(folder: Path) -> list[dict]:
    """metrics.jsonl of a run folder (or the file itself)."""
    p = Path(folder)
    p = p / "metrics.jsonl" if p.is_dir() else p
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def last_episodes(folder: Path, k: int = 1) -> dict[int, list[dict]]:
    """seed -> its last k rows by episode."""
    by = {}
    for r in rows(folder):
        by.setdefault(r.get("seed", 0), []).append(r)
    return {s: sorted(rs, key=lambda r: r["episode"])[-k:] for s, rs in sorted(by.items())}


def sweep_settings(folder: Path) -> dict[str, dict]:
    """A sweep's summary.json settings by name."""
    return {s["name"]: s for s in load(Path(folder) / "summary.json")["summary"]}
