"""Orbax checkpoints that rebuild themselves: array state plus a JSON copy of the config.

A checkpoint directory holds numbered steps, each with `state` (the pytree) and `meta` (JSON with
the config and counters). Orbax writes a step into a temporary folder and renames it when
complete, so `latest_step` only ever sees whole steps: a run killed mid-save resumes from the step
before. Each step also holds `integrity` (JSON): a SHA-256 of every array's bytes and of the meta,
verified on restore, so flipped bytes are found as surely as a truncated file. Restoring checks every
array's shape against what the config expects first, so a checkpoint of another model shape fails
with one line naming the array, the shapes and the config fields that differ. A damaged step fails
with one line (`Damaged`); `load` then falls back to the newest intact step and says which.

Only what changed: arrays named in `save(sliced=...)` (a run's buffer, whose axis 1 is
the episode slot) are stored slice by slice (one file per slot, over all runs) in `slices/`
beside the steps, each file named by the SHA-256 of its bytes and written once: a step writes only
the episodes that are new since any step before it. A slice file is complete before the step that
names it commits (written under a temporary name, then renamed), so a kill leaves at most unnamed
files; a damaged slice fails every step that names it, and restore moves it aside so that a resumed
run writes it again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

from mjx_mbrl.core.config import RETIRED, Config
from mjx_mbrl.core import devices


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be restored; the message is one line."""


class Damaged(CheckpointError):
    """A step whose files are incomplete, unreadable or do not match their checksums."""


KINDS = ("model", "policy", "planner-sweep")


@dataclass(frozen=True)
class RunMeta:
    """What a checkpoint step says of its run besides the config: written by the host loop
    (run/host.py) alone, read by resume, load_run, zero-shot, sweep --checkpoint and restore."""

    kind: str  # one of KINDS: a learned model's runs (train, learning sweep), Brax policies, a planner sweep
    done: int  # host-loop steps done (phases, seeds, or (group, episode) batches)
    steps: list = field(default_factory=list)  # every step's name, in order
    rows: list = field(default_factory=list)  # the metrics rows so far (metrics.jsonl)
    runs: int = 0  # runs of the job (seeds, or settings x seeds; a policy run's stored policies: `done`)
    labels: list = field(default_factory=list)  # labels[b] heads run b's rows
    ident: dict = field(default_factory=dict)  # besides the config, what a resumed run must match
    robot: str = "mjx"  # the robot the data came from (mjx, or the host robot's class)
    batch: dict | None = None  # devices.Batch.meta(): how the batch is stored over processes
    extra: dict = field(default_factory=dict)  # the job's own counters (a planner sweep's wall time)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"RunMeta.kind: unknown {self.kind!r}")

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "RunMeta":
        if "kind" not in d:  # written before the typed record (2026-12-17): translate its keys
            policy = d.get("policy")
            d = {"kind": "policy" if policy else "model", "done": d.get("next_phase", d.get("seeds", 0)),
                 "steps": d.get("phases", []), "rows": d.get("rows", []), "runs": d.get("seeds", 0),
                 "labels": d.get("labels", []), "ident": {**(policy or {}), **({"keys": d["keys"]} if "keys" in d else {})},
                 "robot": d.get("robot", "mjx"), "batch": d.get("batch")}
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


def _ocp():
    import orbax.checkpoint as ocp

    return ocp


def _manager(directory, create: bool):
    ocp = _ocp()
    options = ocp.CheckpointManagerOptions(enable_async_checkpointing=False, create=create, max_to_keep=None)
    # explicit handlers, so that a fresh process can read metadata before any save or restore
    handlers = {"state": ocp.StandardCheckpointHandler(), "meta": ocp.JsonCheckpointHandler(),
                "integrity": ocp.JsonCheckpointHandler()}
    return ocp.CheckpointManager(Path(directory).resolve(), options=options, item_handlers=handlers)


def _digest(x) -> str:
    x = np.ascontiguousarray(np.asarray(x))
    h = hashlib.sha256(f"{x.dtype.str}{x.shape}".encode())
    h.update(memoryview(x).cast("B"))
    return h.hexdigest()


def _digest_json(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def _digests(tree) -> dict[str, str]:
    return {_path_str(p): _digest(leaf) for p, leaf in jax.tree_util.tree_leaves_with_path(devices.host(tree))}


SLICES = "slices"  # the folder of slice files, beside the steps
_PLACEHOLDER = np.zeros((), np.uint8)  # what the orbax state holds in place of a sliced array


def _at_paths(tree, paths, fn):
    """`tree` with each leaf whose path string is in `paths` replaced by fn(path, leaf)."""
    return jax.tree_util.tree_map_with_path(lambda p, x: fn(_path_str(p), x) if _path_str(p) in paths else x, tree)


def _write_slices(directory: Path, host_tree, sliced) -> dict:
    """Each array of `sliced` (paths) as one file per index of its axis 1 in directory/slices,
    the files that exist already left alone; {path: {shape, dtype, slices: [digest per index]}}."""
    folder = directory / SLICES
    folder.mkdir(parents=True, exist_ok=True)
    index = {}
    for p, x in jax.tree_util.tree_leaves_with_path(host_tree):
        name = _path_str(p)
        if name not in sliced:
            continue
        x = np.asarray(x)
        digests = []
        for j in range(x.shape[1]):
            part = np.ascontiguousarray(x[:, j])
            d = _digest(part)
            target = folder / f"{d}.npy"
            if not target.exists():
                tmp = folder / f".{d}.{os.getpid()}.{threading.get_ident()}.tmp"
                try:
                    with open(tmp, "wb") as f:
                        np.save(f, part)
                except OSError:
                    tmp.unlink(missing_ok=True)  # a full disk: no partial file stays behind
                    raise
                os.replace(tmp, target)
            digests.append(d)
        index[name] = {"shape": list(x.shape), "dtype": x.dtype.str, "slices": digests}
    return index


def _read_slices(directory: Path, step: int, index: dict) -> dict:
    """{path: array} from the slice files `index` names; Damaged for a missing or unreadable one."""
    out = {}
    for name, rec in index.items():
        parts = []
        for d in rec["slices"]:
            f = directory / SLICES / f"{d}.npy"
            try:
                parts.append(np.load(f, allow_pickle=False))
            except Exception as e:
                if f.exists():  # unreadable: out of the way, so that a resumed run writes it again
                    _move_aside(directory, f)
                raise Damaged(f"checkpoint {directory} step {step}: slice {d[:12]} of {name} is missing or "
                              f"unreadable ({_brief(e)})") from None
        x = np.stack(parts, 1)
        if list(x.shape) != rec["shape"] or x.dtype.str != rec["dtype"]:
            raise Damaged(f"checkpoint {directory} step {step}: the slices of {name} do not make its shape")
        out[name] = x
    return out


def _set_aside_bad_slices(directory: Path, index: dict) -> None:
    """Move the slice files whose bytes no longer match their names into <directory>-damaged/slices/."""
    for rec in index.values():
        for d in set(rec["slices"]):
            f = directory / SLICES / f"{d}.npy"
            try:
                good = f.exists() and _digest(np.load(f, allow_pickle=False)) == d
            except Exception:
                good = False
            if f.exists() and not good:
                _move_aside(directory, f)


def _move_aside(directory: Path, f: Path) -> None:
    target = directory.with_name(directory.name + "-damaged") / SLICES
    target.mkdir(parents=True, exist_ok=True)
    shutil.move(str(f), str(target / f.name))


def save(directory, step: int, tree: Any, cfg: Config, meta: RunMeta | None = None, sliced=()) -> None:
    """Write `tree` (a pytree of arrays), {config, **meta} and their checksums as checkpoint `step`.
    `sliced`: paths of arrays (axis 1 the episode slot) stored as slice files, each written once
    (one process only; with several, everything goes into the step)."""
    ocp = _ocp()
    payload = json.loads(json.dumps({"config": cfg.to_dict(), **(meta.to_json() if meta else {})}))  # as it reads back
    host_tree = devices.host(tree)
    integrity = {"arrays": _digests(host_tree), "meta": _digest_json(payload)}
    sliced = set(sliced) if jax.process_count() == 1 else set()
    if sliced:
        integrity["slices"] = _write_slices(Path(directory).resolve(), host_tree, sliced)
        tree = _at_paths(host_tree, sliced, lambda _, x: _PLACEHOLDER)
    mngr = _manager(directory, create=True)
    try:
        mngr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(tree), meta=ocp.args.JsonSave(payload),
                                                integrity=ocp.args.JsonSave(integrity)))
        mngr.wait_until_finished()
    finally:
        mngr.close()


class Saver:
    """`save`, one step at a time; with `background` in a thread, so that the caller's next step
    runs while this one is written (host I/O off the critical path). The arrays are read
    in that thread; jax arrays are immutable and nothing here donates them, so the caller may go
    on. `wait` blocks until the step is complete (committed: `latest_step` sees it) and raises what
    the write raised. In the background for one process only: a multi-process save is collective."""

    def __init__(self, background: bool = True):
        self.background = background
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None

    def start(self, step: int, saving: Callable[[], None], files=()) -> None:
        """Make the calls in `files` (the step's other files), then `saving()` (step `step`'s save,
        e.g. a functools.partial of `save`): a kill between the two leaves the step to be run again,
        and its files with it."""
        self.wait()

        def write():
            for f in files:
                f()
            saving()
        if not self.background:
            write()
            return

        def run():
            try:
                write()
            except BaseException as e:  # handed to the caller's thread by wait()
                self._error = e
        self._thread = threading.Thread(target=run, name=f"checkpoint-{step}")
        self._thread.start()

    def wait(self) -> None:
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        error, self._error = self._error, None
        if error is not None:
            raise error


def latest_step(directory) -> int | None:
    found = steps(directory)
    return found[-1] if found else None


def steps(directory) -> list[int]:
    """The complete steps in `directory`, oldest first."""
    if not Path(directory).is_dir():
        return []
    mngr = _manager(directory, create=False)
    try:
        return sorted(mngr.all_steps())
    finally:
        mngr.close()


def _integrity(mngr, directory: Path, step: int) -> dict | None:
    """The step's checksums; None for a step written before they were (nothing to verify)."""
    if not (directory / str(step) / "integrity").is_dir():
        return None
    try:
        return _ocp_restore(mngr, step, integrity=_ocp().args.JsonRestore())["integrity"]
    except Exception as e:
        raise Damaged(f"checkpoint {directory} step {step}: unreadable checksums ({_brief(e)})") from None


def checksums(directory, step: int) -> dict | None:
    """The checksums written with `step`: {"arrays": {name: sha256}, "meta": sha256}."""
    mngr = _manager(directory, create=False)
    try:
        return _integrity(mngr, Path(directory), step)
    finally:
        mngr.close()


def _ocp_restore(mngr, step, **items):
    return mngr.restore(step, args=_ocp().args.Composite(**items))


def load_meta(directory, step: int | None = None) -> tuple[int, Config, RunMeta]:
    """(step, config, meta) of checkpoint `step`; by default of the newest step whose meta is intact
    (a run's config is the same in all its steps). Damaged if that step's meta is not."""
    directory = Path(directory)
    if step is None:
        problem = None
        for s in reversed(_resolve_steps(directory)):
            try:
                return load_meta(directory, s)
            except Damaged as e:
                problem = problem or e
        raise problem
    mngr = _manager(directory, create=False)
    try:
        integrity = _integrity(mngr, directory, step)
        try:
            meta = _ocp_restore(mngr, step, meta=_ocp().args.JsonRestore())["meta"]
        except Exception as e:
            raise Damaged(f"checkpoint {directory} step {step}: unreadable metadata ({_brief(e)})") from None
        if integrity is not None and _digest_json(meta) != integrity.get("meta"):
            raise Damaged(f"checkpoint {directory} step {step}: its metadata does not match its checksum")
        saved = meta.pop("config")
        cfg = Config.from_dict(saved)
    finally:
        mngr.close()
    return step, cfg, _with_learner(RunMeta.from_json(meta), saved) if meta else None


def _with_learner(meta: RunMeta, saved_config: dict) -> RunMeta:
    """A policy saved when the config carried the Brax learners' sections (RETIRED) records its
    learner's section there; a newer one in its ident: the ident holds it either way."""
    algo = meta.ident.get("algo")
    if meta.kind != "policy" or "learner" in meta.ident or algo not in RETIRED or algo not in saved_config:
        return meta
    return dataclasses.replace(meta, ident={**meta.ident, "learner": saved_config[algo]})


def restore(directory, template: Any, step: int | None = None, cfg: Config | None = None) -> Any:
    """Restore checkpoint `step` (default: the latest) into the structure and shapes of `template`
    (arrays or ShapeDtypeStructs), verifying every array against its checksum. `cfg`, the config
    the template was built from, names differing fields."""
    directory = Path(directory)
    step = _resolve_steps(directory)[-1] if step is None else step
    mngr = _manager(directory, create=False)
    try:
        integrity = _integrity(mngr, directory, step)
        try:
            saved = mngr.item_metadata(step)["state"]
        except Exception as e:
            raise Damaged(f"checkpoint {directory} step {step} is incomplete or corrupt ({_brief(e)})") from None
        # a multi-process run stores its batch padded to its device count (Batch.stored): read the
        # padded arrays and keep the batch's own runs
        try:
            batch = _ocp_restore(mngr, step, meta=_ocp().args.JsonRestore())["meta"].get("batch")
        except Exception:
            batch = None  # load_meta says what is wrong with it
        size, stored = (batch["size"], batch["stored"]) if batch else (None, None)
        if stored != size:
            template = jax.tree.map(lambda x: jax.ShapeDtypeStruct((stored,) + x.shape[1:], x.dtype)
                                    if x.shape[:1] == (size,) else x, template)
        index = (integrity or {}).get("slices", {})
        have = {**_shapes(saved), **{name: tuple(rec["shape"]) for name, rec in index.items()}}
        _check_shapes(directory, step, have, _shapes(template), cfg)
        parts = _read_slices(directory, step, index)
        template = _at_paths(template, set(index), lambda _, x: jax.ShapeDtypeStruct((), np.uint8))
        # onto this process's first device, whatever the topology it was saved from (a sweep sharded
        # over 8 GPUs resumes or serves zero-shot on 1); the runner re-shards what it restores
        one = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=one), template)
        try:
            with _quiet_on_failure():
                tree = _ocp_restore(mngr, step, state=_ocp().args.StandardRestore(abstract))["state"]
        except Exception as e:
            raise Damaged(f"checkpoint {directory} step {step} is incomplete or corrupt ({_brief(e)})") from None
    finally:
        mngr.close()
    tree = _at_paths(tree, set(index), lambda name, _: jax.device_put(parts[name], one))
    if integrity is not None:
        have = _digests(tree)
        bad = sorted(k for k, v in integrity["arrays"].items() if have.get(k) != v)
        if any(k in index for k in bad):
            _set_aside_bad_slices(directory, {k: index[k] for k in bad if k in index})
        if bad:
            more = f" (and {len(bad) - 1} more arrays)" if len(bad) > 1 else ""
            raise Damaged(f"checkpoint {directory} step {step} is damaged: {bad[0]}{more} does not match its checksum")
    if stored != size:
        tree = jax.tree.map(lambda x: x[:size] if x.shape[:1] == (stored,) else x, tree)
    return tree


@contextlib.contextmanager
def _quiet_on_failure():
    """Orbax reads arrays concurrently under asyncio: when one read fails (a truncated file), the
    event loop closes while TensorStore still completes the others, and each completion prints a
    traceback ("Event loop is closed") from its thread; each abandoned read coroutine prints
    another when it is freed ("Exception ignored in"). Hold what is written to stderr (the file
    descriptor: the threads write there) while the restore runs and pass it on if it succeeds; if it
    fails, wait for the stragglers, drop their noise, and from then on drop the abandoned reads'."""
    sys.stderr.flush()
    held, saved = tempfile.TemporaryFile(), os.dup(2)
    os.dup2(held.fileno(), 2)
    failed = False
    try:
        yield
    except BaseException:
        failed = True
        raise
    finally:
        if failed:
            size, still = -1, 0
            while still < 3:  # until 30 ms pass with nothing new written
                time.sleep(0.01)
                now = os.fstat(held.fileno()).st_size
                still, size = (still + 1 if now == size else 0), now
            if not getattr(sys.unraisablehook, "drops_orbax_reads", False):
                sys.unraisablehook = _dropping_orbax_reads(sys.unraisablehook)
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        if not failed:
            held.seek(0)
            sys.stderr.write(held.read().decode(errors="replace"))
        held.close()


def _dropping_orbax_reads(hook):
    def drop(unraisable):
        if getattr(unraisable.object, "__qualname__", "") != "_read_array_index_and_device_put":
            hook(unraisable)
    drop.drops_orbax_reads = True
    return drop


class Loaded(NamedTuple):
    step: int
    cfg: Config
    meta: RunMeta
    tree: Any


def load(directory, template_for: Callable[[int, Config, RunMeta], Any], cfg: Config | None = None) -> Loaded:
    """The newest intact step, restored into `template_for(step, its config, its meta)` (which may
    raise CheckpointError to refuse the run; that ends the search). Damaged newer steps are skipped
    with one line on stderr that names them and the step used; no intact step is a CheckpointError."""
    directory = Path(directory)
    damaged: list[Damaged] = []
    for step in reversed(_resolve_steps(directory)):
        try:
            _, saved_cfg, meta = load_meta(directory, step)
            tree = restore(directory, template_for(step, saved_cfg, meta), step, cfg or saved_cfg)
        except Damaged as e:
            damaged.append(e)
            continue
        if damaged:
            also = f" (and {len(damaged) - 1} newer damaged steps)" if len(damaged) > 1 else ""
            print(f"mjx-mbrl: {damaged[0]}{also}; using step {step}, the newest intact one", file=sys.stderr)
        return Loaded(step, saved_cfg, meta, tree)
    raise CheckpointError(f"no intact checkpoint in {directory}: all {len(damaged)} steps are damaged (the newest: "
                          f"{str(damaged[0]).replace(f'checkpoint {directory} ', '')})" if damaged else
                          f"no complete checkpoint in {directory}")


def set_aside(directory, after: int) -> None:
    """Move the steps newer than `after` (damaged ones that `load` skipped) out of the way, into
    <directory>-damaged/ (kept for a look), so that the run can write those steps again. With
    several processes, every one calls this (listing the steps is collective); process 0 moves."""
    directory = Path(directory)
    newer = [s for s in _resolve_steps(directory) if s > after]
    for step in newer if devices.is_primary() else []:
        target = directory.with_name(directory.name + "-damaged") / str(step)
        n = 1
        while target.exists():
            target, n = target.with_name(f"{step}.{n}"), n + 1
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(directory / str(step)), str(target))
    devices.barrier("set_aside")


def _resolve_steps(directory: Path) -> list[int]:
    if not directory.is_dir():
        raise CheckpointError(f"no checkpoint directory {directory}")
    found = steps(directory)
    if not found:
        raise CheckpointError(f"no complete checkpoint in {directory}")
    return found


def _path_str(path) -> str:
    parts = []
    for k in path:
        for attr in ("key", "name", "idx"):
            if hasattr(k, attr):
                parts.append(str(getattr(k, attr)))
                break
        else:
            parts.append(str(k))
    return ".".join(parts)


def _shapes(tree) -> dict[str, tuple]:
    return {_path_str(p): tuple(getattr(leaf, "shape", ())) for p, leaf in jax.tree_util.tree_leaves_with_path(tree)
            if leaf is not None}


def _check_shapes(directory, step, have: dict, want: dict, cfg: Config | None) -> None:
    """`have` (the step's array shapes by path) against `want` (the template's)."""
    problem = None
    missing = sorted(set(want) - set(have))
    extra = sorted(set(have) - set(want))
    if missing:
        problem = f"it lacks {missing[0]}" + (f" and {len(missing) - 1} more arrays" if len(missing) > 1 else "")
    elif extra:
        problem = f"it has {extra[0]}, which the config does not expect"
    else:
        for name in sorted(want):
            if have[name] != want[name]:
                problem = f"{name} has shape {have[name]}, the config expects {want[name]}"
                break
    if problem is None:
        return
    differs = ""
    if cfg is not None:
        try:
            _, saved_cfg, _ = load_meta(directory, step)
            # fields that set array shapes first
            shape_fields = ("hidden", "history", "capacity", "episode_time", "control_dt")
            fields = sorted(_diff(saved_cfg.portable_dict(), cfg.portable_dict()),
                            key=lambda f: not any(s in f.split(" ")[0] for s in shape_fields))
            if fields:
                differs = "; config fields that differ: " + ", ".join(fields[:4])
        except CheckpointError:
            pass
    raise CheckpointError(f"checkpoint {directory} step {step} does not fit this model: {problem}{differs}")


def _diff(a: dict, b: dict, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += _diff(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.append(f"{prefix}{k} (checkpoint {va}, config {vb})")
    return out


def _brief(e: Exception) -> str:
    text = str(e).split(". See full TensorStore details")[0].strip().splitlines()
    return f"{type(e).__name__}: {text[0][:160]}" if text else type(e).__name__


# -- the learned model with its data ---------------------------------------------------------------


def checkpoint_dir(path) -> Path:
    """A run folder (holding checkpoints/) or the checkpoints folder itself."""
    path = Path(path)
    return path / "checkpoints" if (path / "checkpoints").is_dir() else path
