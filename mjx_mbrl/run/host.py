"""The one host loop. Every long run (`train` on MJX or a host robot, both sweep kinds' evaluation
and learning, `baseline`, `bench protocol`) is a `Job`: a list of named steps over a state. The
loop checks and performs resume, drives the progress bar, saves a checkpoint and the files the
step returned after every step (in the background while the next step runs), writes
metrics.jsonl (and TensorBoard scalars) and calls `on_saved` once that checkpoint is complete.

`claim` is the one place that takes a run folder's lock (and refuses a folder that holds another
run): `run` holds the job's folder through it for the whole job; a learning sweep (sweep.learning)
holds its folder through it while each group runs as a job in a folder of its own, and zero-shot
(zeroshot.zero_shot), which runs no job, holds its folder through it too.

A step is a deterministic function of the checkpointed state, so a run killed at any point and
resumed from its newest intact checkpoint writes the same rows as one never killed."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax

from mjx_mbrl.core import devices
from mjx_mbrl.core.config import Config
from mjx_mbrl.io import checkpoint, results
from mjx_mbrl.io.checkpoint import CheckpointError, RunMeta
from mjx_mbrl.sim.robot import physics_impl


@dataclass(frozen=True)
class Options:
    """How a run is hosted (what the CLI's common flags set)."""

    out: Path
    resume: bool = False
    progress: bool = True
    video: bool = True
    seed: int = 0  # the runs' key streams start from PRNGKey(seed)
    on_saved: Callable[[int], None] | None = None  # after each step's checkpoint and rows (steps done)
    tensorboard: bool = False  # also write the rows as TensorBoard scalars into out/tensorboard
    background_saves: bool = True  # write each checkpoint while the next step runs (one process)

    def at(self, out) -> "Options":
        """The same options for another folder (a sweep's group)."""
        return dataclasses.replace(self, out=Path(out))


class StepResult(NamedTuple):
    """What a job's step returns. `files`: the calls that write its files besides its rows (a
    rollout archive); the loop makes them just before that step's checkpoint (both in the
    background while the next step runs), so a step whose checkpoint is complete has its files. A
    plain (state, rows, note) is a StepResult without files."""

    state: Any
    rows: list[dict]
    note: str = ""
    files: tuple[Callable[[], None], ...] = ()


class Job:
    """What the loop runs. Subclasses set the attributes and implement `init`, `template` and `step`."""

    cfg: Config  # saved with every checkpoint; a resume must match it
    kind: str  # checkpoint.KINDS
    steps: list[str]  # the steps' names, in order
    labels: list[dict]  # labels[b] heads run b's rows
    ident: dict = {}  # besides the config, what a resumed run must match (JSON)
    robot: str = "mjx"
    unit: str = "phase"
    x_axis: str = "env_steps"  # the row field TensorBoard steps along (rows without it: their index)
    sliced: tuple[str, ...] = ()  # stored arrays saved slice by slice along axis 1 (checkpoint.save)
    batch_layout: dict | None = None  # how the batch is stored over processes (devices.Batch.meta), for restore

    def init(self) -> Any:
        """The state before the first step."""
        raise NotImplementedError

    def template(self, done: int, meta: RunMeta) -> Any:
        """The abstract checkpointed tree after `done` steps (what `stored` gives then)."""
        raise NotImplementedError

    def step(self, i: int, state, emit: Callable) -> StepResult:
        """Run step i: StepResult(new state, its metrics rows, a progress note, the files it writes).
        emit(rows, note) hands rows over before the step ends (a long step's evaluations); they are
        then not returned again."""
        raise NotImplementedError

    def describe(self, i: int, state) -> str:
        return self.steps[i]

    def stored(self, state) -> Any:
        """The tree a checkpoint holds of `state`."""
        return state

    def restored(self, tree, meta: RunMeta) -> Any:
        """The state from a checkpoint's tree (inverse of `stored`)."""
        return tree

    def prepare(self, state, opts: Options) -> None:
        """Before the first step to run (fresh or resumed): compiles started ahead, the folder its
        steps write their own files into (opts.out)."""

    def resumes(self, meta: RunMeta) -> bool:
        """Whether a checkpoint of these runs (besides the config) is this job's to continue."""
        return meta.labels == self.labels and meta.steps == list(self.steps)

    def finish(self, res: "Result", opts: Options) -> Any:
        """After the last step, still holding the folder: figures, summaries (Result.output)."""


@dataclass
class Result:
    state: Any
    rows: list[dict]
    meta: RunMeta | None
    timings: list[dict] = field(default_factory=list)  # per step run here: {"step", "run_s", "io_s"}
    setup_s: float = 0.0  # from the call to the first step: restore or init, and job.prepare
    output: Any = None  # what job.finish returned


# what each kind of run folder holds, as the refusals name it
WHAT = {"model": "model checkpoint (mjx-mbrl train)", "policy": "policy checkpoint (mjx-mbrl baseline)",
        "planner-sweep": "planner sweep's checkpoint (mjx-mbrl sweep --kind planner)",
        "checkpoint": "checkpointed run", "learning-sweep": "learning sweep (mjx-mbrl sweep --kind learning)",
        "zero-shot": "zero-shot run (mjx-mbrl zero-shot)", "files": "run's files"}


def held(out, detail: bool = True) -> str | None:
    """The kind of run the folder `out` holds (a key of WHAT), None if it holds none: a checkpoint's
    kind (detail=False: "checkpoint", without reading its metadata), a learning sweep's groups, a
    zero-shot's summary, or other runs' rows."""
    out = Path(out)
    if not out.is_dir():
        return None
    if checkpoint.latest_step(out / "checkpoints") is not None:
        if not detail:
            return "checkpoint"
        try:
            return checkpoint.load_meta(out / "checkpoints")[2].kind
        except (CheckpointError, AttributeError):
            return "checkpoint"  # no intact metadata: the host loop's resume says what is wrong
    if (out / "runs").is_dir() and any((out / "runs").glob("group*")):
        return "learning-sweep"
    try:
        if "task" in json.loads((out / "summary.json").read_text()):
            return "zero-shot"
    except (OSError, ValueError, TypeError):
        pass
    for name in ("metrics.jsonl", "results.csv", "summary.json"):
        f = out / name
        if f.is_file() and f.stat().st_size > 0:
            return "files"
    return None


@contextlib.contextmanager
def claim(out, kind: str, resume: bool = False, resumable: bool = True):
    """Hold the run folder `out` (its lock) for a run of `kind` before any work: refused in one line
    (CheckpointError) if it holds another kind of run, or a run of this kind without --resume; a
    --resume of a folder that holds no run says in one line that it starts afresh."""
    out = Path(out)
    with results.exclusive(out):
        have = held(out, detail=kind not in checkpoint.KINDS)  # a checkpoint's own kind: checked on resume
        same = have == kind or (have == "checkpoint" and kind in checkpoint.KINDS)
        if have is not None and not same:
            raise CheckpointError(f"{out} holds a {WHAT[have]}, not a {WHAT[kind]}: choose another --out")
        if have is not None and not resume:
            raise CheckpointError(f"{out} already holds a run: pass --resume to continue it, or choose another --out"
                                  if resumable else f"{out} already holds a {WHAT[kind]}: choose another --out")
        if have is None and resume and results.is_primary():
            print(f"mjx-mbrl: {out} holds no run to resume: starting afresh", file=sys.stderr)
        yield out


def run(job: Job, opts: Options) -> Result:
    """Every step of `job` not done yet, with a checkpoint in opts.out/checkpoints after each."""
    if job.kind == "model":  # the device bytes its batch needs, checked before anything compiles
        devices.check_fits(devices.run_bytes(job.cfg, len(job.labels)))
    with claim(opts.out, job.kind, opts.resume):
        res = _run(job, opts)
        res.output = job.finish(res, opts)
        return res


def _meta(job: Job, done: int, rows: list[dict]) -> RunMeta:
    return RunMeta(kind=job.kind, done=done, steps=list(job.steps), rows=rows, runs=len(job.labels),
                   labels=job.labels, ident=job.ident, robot=job.robot, batch=job.batch_layout)


def _start(job: Job, ckpt: Path) -> tuple[Any, list[dict], int, RunMeta | None]:
    """Where the run continues: the newest intact checkpoint (a damaged newer one set aside), or
    job.init() where there is none. Returns (state, rows, steps done, meta)."""
    if checkpoint.latest_step(ckpt) is None:  # claim refused one without --resume
        return job.init(), [], 0, None
    step, _, meta, tree = checkpoint.load(ckpt, lambda s, c, m: _template_for(job, ckpt, c, m), job.cfg)
    checkpoint.set_aside(ckpt, step)
    if meta.done < len(job.steps):
        print(f"resuming after {job.unit} {meta.done}/{len(job.steps)} ({job.steps[meta.done - 1]})", file=sys.stderr)
    return job.restored(tree, meta), list(meta.rows), meta.done, meta


class _Saves:
    """The checkpoint being written. One process: a step's checkpoint and files are written while
    the next step runs; its rows go to metrics.jsonl (and on_saved is called) once it is complete,
    so the file runs ahead of the newest checkpoint by no more than emit's rows. Several processes
    save in line (collective)."""

    def __init__(self, opts: Options, rows: list[dict], board: "_Board | None"):
        self.saver = checkpoint.Saver(opts.background_saves and jax.process_count() == 1)
        self.opts, self.rows, self.board = opts, rows, board
        self.pending: tuple | None = None  # (steps done, its rows) of the checkpoint being written

    def start(self, job: Job, state, meta: RunMeta, files, new: list[dict]) -> None:
        """The checkpoint after meta.done steps, with the step's files and its rows `new`."""
        saving = functools.partial(checkpoint.save, Path(self.opts.out) / "checkpoints", meta.done, job.stored(state),
                                   job.cfg, meta, job.sliced)
        self.saver.start(meta.done, saving, files)
        self.pending = (meta.done, new)
        if not self.saver.background:
            self.committed()

    def committed(self) -> None:
        done, self.pending = self.pending, None  # a failed write drops its rows: the checkpoint's rows are the truth
        self.saver.wait()
        if done is not None:
            results.write_jsonl(Path(self.opts.out) / "metrics.jsonl", self.rows)
            if self.board:
                self.board.add(done[1])
            if self.opts.on_saved is not None:
                self.opts.on_saved(done[0])

    def abandon(self) -> None:
        """A step failed or was interrupted: the checkpoint before it is still completed."""
        if self.pending is not None:
            try:
                self.committed()
            except Exception:
                pass  # the exception in flight says what went wrong first


def _run(job: Job, opts: Options) -> Result:
    t_start = time.perf_counter()
    out = Path(opts.out)
    ckpt = out / "checkpoints"
    state, rows, start, meta = _start(job, ckpt)
    out.mkdir(parents=True, exist_ok=True)
    # the kill may have come between a checkpoint and its rows: the checkpoint's rows are the truth
    results.write_jsonl(out / "metrics.jsonl", rows)
    board = _Board(out, job) if opts.tensorboard else None
    if board:
        board.restart(rows)
    job.prepare(state, opts)
    jax.block_until_ready(state)
    setup_s = time.perf_counter() - t_start
    bar = results.progress_bar(len(job.steps), start, opts.progress, unit=job.unit)
    timings = []

    def emit(new: list[dict], note: str = "") -> None:
        rows.extend(new)
        results.write_jsonl(out / "metrics.jsonl", rows)
        if board:
            board.add(new)
        if note:
            bar.set_postfix_str(note)
            bar.refresh()

    saves = _Saves(opts, rows, board)
    try:
        for i in range(start, len(job.steps)):
            bar.set_description(job.describe(i, state))
            t0 = time.perf_counter()
            state, new, note, files = StepResult(*job.step(i, state, emit))
            jax.block_until_ready(state)
            t1 = time.perf_counter()
            saves.committed()  # the step before's checkpoint, written while this one ran
            rows.extend(new)
            meta = _meta(job, i + 1, rows)
            saves.start(job, state, meta, files, new)
            timings.append({"step": job.steps[i], "run_s": t1 - t0, "io_s": time.perf_counter() - t1})
            bar.set_postfix_str(f"{t1 - t0:.0f}s {note}".strip())
            bar.update(1)
        t2 = time.perf_counter()
        saves.committed()  # the last step's
        if timings:
            timings[-1]["io_s"] += time.perf_counter() - t2
    finally:
        saves.abandon()
        bar.close()
        if board:
            board.close()
    return Result(state, rows, meta, timings, setup_s)


def _template_for(job: Job, ckpt: Path, saved_cfg: Config, meta: RunMeta):
    changed = [f for f in saved_cfg.differences(job.cfg) if f != "sim.impl" or
               physics_impl(saved_cfg.sim, worlds=1) != physics_impl(job.cfg.sim, worlds=1)]  # the same physics here
    if changed:
        raise CheckpointError(f"{ckpt} was written with another config ({', '.join(changed)} differ); rerun "
                              f"without --resume or with the same arguments")
    if meta is not None and meta.kind != job.kind:
        raise CheckpointError(f"{ckpt} is a {WHAT[meta.kind]}, not a {WHAT[job.kind]}")
    if meta is None or meta.ident != _json(job.ident) or not job.resumes(meta) \
            or meta.robot != job.robot:
        raise CheckpointError(f"{ckpt} was written for other runs or other arguments (grid, seed count, --seed, "
                              f"steps or robot); rerun without --resume or with the same arguments")
    return job.template(meta.done, meta)


def _json(x):
    import json

    return json.loads(json.dumps(x))  # as it reads back from a checkpoint (tuples as lists)


def run_name(label: dict) -> str:
    """A run's TensorBoard folder: its label's fields (e.g. 'seed=0', 'setting=1,n=5,seed=0')."""
    return ",".join(f"{k}={v}" for k, v in label.items()) or "run"


class _Board:
    """TensorBoard scalars of the rows: one event folder per run (label), one tag per numeric field,
    stepped along the job's x_axis. Rewritten from the checkpoint's rows on resume, so that the
    events equal metrics.jsonl whatever a kill cut off."""

    def __init__(self, out: Path, job: Job):
        self.dir, self.job, self.writers = out / "tensorboard", job, {}

    def restart(self, rows: list[dict]) -> None:
        import shutil

        if results.is_primary():
            shutil.rmtree(self.dir, ignore_errors=True)
        self.add(rows)

    def add(self, rows: list[dict]) -> None:
        if not results.is_primary():
            return
        from tensorboardX import SummaryWriter

        label_keys = set().union(*(lab.keys() for lab in self.job.labels)) if self.job.labels else {"seed"}
        for r in rows:
            name = run_name({k: r[k] for k in r if k in label_keys})
            if name not in self.writers:
                self.writers[name] = SummaryWriter(str(self.dir / name), flush_secs=1)
            w = self.writers[name]
            x = r.get(self.job.x_axis, r.get("episode", 0))
            for k, v in r.items():
                if k in label_keys or k == self.job.x_axis or isinstance(v, str) or v is None:
                    continue
                w.add_scalar(k, float(v), int(x))
        for w in self.writers.values():
            w.flush()

    def close(self) -> None:
        for w in self.writers.values():
            w.close()
