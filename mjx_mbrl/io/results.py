"""What a run leaves on disk, in one schema: metrics rows (one per run and episode), atomic JSONL
and JSON writers, the rollout archive that plots, videos and `render` read, and the progress bar."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from pathlib import Path

import jax
import numpy as np

from mjx_mbrl.io.checkpoint import CheckpointError
from mjx_mbrl.core.config import Config, RobotConfig
from mjx_mbrl.core.devices import is_primary
from mjx_mbrl.core.metrics import METRICS


@contextlib.contextmanager
def exclusive(out: Path):
    """Hold `out` (created if needed) as this process's run folder: a second writer, in this process
    or another, is refused in one line instead of mixing its files with the first's (an advisory
    lock on out/.lock, released when the run ends or its process dies)."""
    import fcntl

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not is_primary():  # with several processes, process 0 holds the folder for them all
        yield out
        return
    f = open(out / ".lock", "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "?"
        f.close()
        raise CheckpointError(f"{out} is being written by another run (process {holder}); wait for it to "
                              f"finish or choose another --out") from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    try:
        yield out
    finally:
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()


def progress_bar(total: int, start: int, enabled: bool, unit: str = "phase"):
    from tqdm import tqdm

    # with several processes, process 0 shows the progress for them all
    return tqdm(total=total, initial=start, disable=not (enabled and is_primary()), unit=unit, file=sys.stderr,
                dynamic_ncols=True)


def episode_rows(metrics: dict, lengths, first: int, steps_before, kind: str, labels=None) -> list[dict]:
    """One row per run and episode. metrics: arrays (runs, episodes); lengths likewise;
    steps_before (runs,): valid transitions collected before these episodes; labels[b] (default
    {"seed": b}) heads run b's rows."""
    m = jax.tree.map(np.asarray, metrics)
    lengths = np.asarray(lengths)
    rows = []
    for s in range(lengths.shape[0]):
        steps = int(steps_before[s])
        for j in range(lengths.shape[1]):
            steps += int(lengths[s, j])
            rows.append({**(labels[s] if labels else {"seed": s}), "episode": first + j, "kind": kind,
                         "env_steps": steps, **{k: round(float(m[k][s, j]), d) for k, d in METRICS.items()},
                         "fell": bool(m["fell"][s, j]), "length": int(m["length"][s, j])})
    return rows


def save_rollout(out: Path, eps, first: int, robot_cfg: RobotConfig, name: str = "rollout_latest.npz") -> None:
    """Episodes (runs, episodes, ...), e.g. the latest phase's: what plots, videos and `render` read
    (with the robot's control step and MJCF file)."""
    if not is_primary():
        return
    tmp = out / (name + ".tmp.npz")
    np.savez_compressed(tmp, obs=np.asarray(eps.obs), true_obs=np.asarray(eps.true_obs), actions=np.asarray(eps.actions), qpos=np.asarray(eps.qpos),
                        length=np.asarray(eps.length), first_episode=first, control_dt=robot_cfg.control_dt,
                        xml_path=robot_cfg.xml_path)
    tmp.replace(out / name)


def dumps(obj, **kw) -> str:
    """JSON text of `obj` with every non-finite float (a diverged run's NaN return) as null: bare
    NaN is not JSON."""
    def clean(x):
        if isinstance(x, float):
            return x if math.isfinite(x) else None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x
    return json.dumps(clean(obj), allow_nan=False, **kw)


def _replace(path: Path, text: str) -> None:
    if not is_primary():
        return  # with several processes, process 0 writes the files
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk: the old file stays, the partial one goes
        raise
    tmp.replace(path)


def write_text(path: Path, text: str) -> None:
    """Replace the file at once (a kill or a full disk leaves the old file or the new one)."""
    _replace(Path(path), text)


def write_jsonl(path: Path, rows: list[dict]) -> None:
    """All rows, one JSON object per line, replacing the file at once."""
    _replace(Path(path), "".join(dumps(r) + "\n" for r in rows))


def write_json(path: Path, obj) -> None:
    _replace(Path(path), dumps(obj, indent=1))


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows under a header of the first row's keys, replacing the file at once."""
    import csv
    import io

    f = io.StringIO()
    w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows)
    _replace(Path(path), f.getvalue())
