"""The one rollout primitive: scan a step function over a sequence of inputs.

Planning through the learned model, planning through the true simulator and evaluating a model on
recorded actions all use this scan; only the step function (and what is recorded) differs.
"""

from __future__ import annotations

from typing import Callable

import jax


def rollout(step: Callable, state, inputs, record: Callable = lambda s, x: s, unroll: int = 1):
    """step(state, input) -> state, scanned over inputs (T, ...).

    Returns (final state, record(new state, input) stacked over the T steps)."""
    def body(s, x):
        s = step(s, x)
        return s, record(s, x)
    return jax.lax.scan(body, state, inputs, unroll=unroll)
