"""Orbax checkpoints that rebuild themselves: array state plus a JSON copy of the config.

A checkpoint directory holds numbered steps, each with `state` (the pytree) and `meta` (JSON with
the config and counters). Orbax writes a step into a temporary folder and renames it when
complete, so `latest_step` only ever sees whole steps: a run killed mid-save resumes from the step
before. Restoring checks every array's shape against what the config expects first, so a
checkpoint of another model shape fails with one line naming the array, the shapes and the config
fields that differ; a damaged checkpoint fails with one line too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax

from mjx_mbrl.config import Config


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be restored; the message is one line."""


def _ocp():
    import orbax.checkpoint as ocp

    return ocp


def _manager(directory, create: bool):
    ocp = _ocp()
    options = ocp.CheckpointManagerOptions(enable_async_checkpointing=False, create=create, max_to_keep=None)
    # explicit handlers, so that a fresh process can read metadata before any save or restore
    handlers = {"state": ocp.StandardCheckpointHandler(), "meta": ocp.JsonCheckpointHandler()}
    return ocp.CheckpointManager(Path(directory).resolve(), options=options, item_handlers=handlers)


def save(directory, step: int, tree: Any, cfg: Config, meta: dict | None = None) -> None:
    """Write `tree` (a pytree of arrays) and {config, **meta} as checkpoint `step`."""
    ocp = _ocp()
    mngr = _manager(directory, create=True)
    payload = {"config": cfg.to_dict(), **(meta or {})}
    mngr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(tree), meta=ocp.args.JsonSave(payload)))
    mngr.wait_until_finished()
    mngr.close()


def latest_step(directory) -> int | None:
    if not Path(directory).is_dir():
        return None
    mngr = _manager(directory, create=False)
    step = mngr.latest_step()
    mngr.close()
    return step


def load_meta(directory, step: int | None = None) -> tuple[int, Config, dict]:
    """(step, config, meta) of checkpoint `step` (default: the latest complete one)."""
    ocp = _ocp()
    directory = Path(directory)
    step = _resolve_step(directory, step)
    mngr = _manager(directory, create=False)
    try:
        meta = mngr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        cfg = Config.from_dict(meta.pop("config"))
    except Exception as e:
        raise CheckpointError(f"checkpoint {directory} step {step}: unreadable metadata ({_brief(e)})") from None
    finally:
        mngr.close()
    return step, cfg, meta


def restore(directory, template: Any, step: int | None = None, cfg: Config | None = None) -> Any:
    """Restore checkpoint `step` into the structure and shapes of `template` (arrays or
    ShapeDtypeStructs). `cfg`, the config the template was built from, names differing fields."""
    ocp = _ocp()
    directory = Path(directory)
    step = _resolve_step(directory, step)
    mngr = _manager(directory, create=False)
    try:
        try:
            saved = mngr.item_metadata(step)["state"]
        except Exception as e:
            raise CheckpointError(f"checkpoint {directory} step {step} is incomplete or corrupt ({_brief(e)})") from None
        _check_shapes(directory, step, saved, template, cfg)
        # onto this process's first device, whatever the topology it was saved from (a sweep sharded
        # over 8 GPUs resumes or serves zero-shot on 1); the runner re-shards what it restores
        one = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=one), template)
        try:
            return mngr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))["state"]
        except Exception as e:
            raise CheckpointError(f"checkpoint {directory} step {step} is incomplete or corrupt ({_brief(e)})") from None
    finally:
        mngr.close()


def _resolve_step(directory: Path, step: int | None) -> int:
    if not directory.is_dir():
        raise CheckpointError(f"no checkpoint directory {directory}")
    latest = latest_step(directory)
    if latest is None:
        raise CheckpointError(f"no complete checkpoint in {directory}")
    return latest if step is None else step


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


def _check_shapes(directory, step, saved, template, cfg: Config | None) -> None:
    have, want = _shapes(saved), _shapes(template)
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
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0][:160]}" if text else type(e).__name__


# -- the learned model with its data ---------------------------------------------------------------


def checkpoint_dir(path) -> Path:
    """A run folder (holding checkpoints/) or the checkpoints folder itself."""
    path = Path(path)
    return path / "checkpoints" if (path / "checkpoints").is_dir() else path
