"""The paper's claims as a registry: one small module per claim (its figure and value, the runs
that test it at the scales smoke / laptop / paper, how a run folder becomes a summary, and the
status that summary earns against a stated criterion); `mjx-mbrl reproduce` runs them and
`mjx-mbrl reproduce --report` writes docs/RESULTS.md from the committed summaries.

A package, not a top-level `experiments/` folder: the CLI imports it (a verb can only reach what
the installed package holds), the tests import it without path tricks, and its layer (above
`baselines`, below `cli`) is checked like every other's in tests/test_structure.py. Its modules
only read run folders and drive the existing verbs; no loop of their own."""

from __future__ import annotations

import importlib

from mjx_mbrl.experiments.spec import Claim

# report order: the paper's figures first, then the project's own claims
MODULES = ("fig4", "interleave", "table1", "fig6a", "fig6b", "fig6c", "fig6d", "fig5_backward", "fig5_turn",
           "fig7", "pybullet", "rough_sim", "transfer", "less_data")


def claims() -> dict[str, Claim]:
    out = {}
    for m in MODULES:
        c = importlib.import_module(f"mjx_mbrl.experiments.{m}").CLAIM
        out[c.name] = c
    return out


def get(name: str) -> Claim:
    cs = claims()
    if name not in cs:
        raise KeyError(f"unknown claim {name!r}; claims: {', '.join(cs)}")
    return cs[name]
