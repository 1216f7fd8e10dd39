"""Configs as text: "section.field=value" overrides (--set), JSON dicts (checkpoints), and the fields
where two configs differ (--resume refusals). Knows nothing of the sections' meaning."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mjx_mbrl.core.errors import ConfigError


def apply(cfg, assignments: list[str]):
    """`cfg` with "section.field=value" strings applied; values parsed as the field's type
    (bool: true/false/1/0; tuples: comma-separated)."""
    for text in assignments:
        if "=" not in text:
            raise ConfigError(f"--set expects section.field=value, got {text!r}")
        path, value = text.split("=", 1)
        section, _, name = path.partition(".")
        sub = getattr(cfg, section, None) if section else None
        if not dataclasses.is_dataclass(sub) or not name or not hasattr(sub, name):
            known = ", ".join(f.name for f in dataclasses.fields(cfg))
            raise ConfigError(f"--set: unknown field {path!r} (sections: {known})")
        current = getattr(sub, name)
        try:
            if isinstance(current, bool):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                new = value.lower() in ("true", "1")
            elif isinstance(current, tuple):
                kind = type(current[0] if current else 0.0)
                new = []
                for v in (v for v in value.split(",") if v):
                    try:
                        new.append(kind(v))
                    except ValueError:
                        raise ConfigError(f"{path}: cannot read {v!r} (in {value!r}) as {kind.__name__}") from None
                new = tuple(new)
            else:
                new = type(current)(value)
        except ConfigError:
            raise
        except ValueError:
            raise ConfigError(f"{path}: cannot read {value!r} as {type(current).__name__}") from None
        cfg = dataclasses.replace(cfg, **{section: dataclasses.replace(sub, **{name: new})})
    return cfg


def from_dict(cls, d: dict):
    """A (nested) config dataclass from its `dataclasses.asdict` form after a JSON round trip."""
    defaults, kwargs = cls(), {}
    for key, value in d.items():
        if not hasattr(defaults, key):
            raise ConfigError(f"unknown config field {cls.__name__}.{key}")
        sub = type(getattr(defaults, key))
        if dataclasses.is_dataclass(sub):
            kwargs[key] = from_dict(sub, value)
        elif key == "xml_path" and not Path(value).is_file() and Path(value).name == Path(getattr(defaults, key)).name:
            # the package's own MJCF, saved from another folder or machine (a moved clone): this copy's
            kwargs[key] = getattr(defaults, key)
        else:
            kwargs[key] = tuple(value) if isinstance(value, list) else value
    return cls(**kwargs)


def portable(cfg) -> dict:
    """asdict without machine-specific paths: for comparing configs across machines."""
    d = dataclasses.asdict(cfg)
    d["robot"].pop("xml_path")
    return d


def differences(a, b) -> list[str]:
    """'section.field' of every portable field where configs `a` and `b` differ."""
    da, db = portable(a), portable(b)
    return [f"{s}.{f}" for s in da for f in da[s] if da[s][f] != db.get(s, {}).get(f)]
