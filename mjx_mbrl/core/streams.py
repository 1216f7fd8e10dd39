"""Named PRNG streams. Every key a run draws starts here: run k of a batch (a seed, or a setting's
seed) from `run_keys`, and each evaluation from its own named stream off the base seed, so that
places meaning the same stream (MJX and a host robot, every setting of a sweep) get the same keys
and different streams never meet (the numbers are arbitrary and fixed: changing one changes every
result drawn from it)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

TRAIN = 1_000_003  # loop.train_phase: the windows of each round, fold_in(fold_in(run key, TRAIN), episodes)
ZERO_SHOT = 77_777  # run/zeroshot.py: evaluation seed s, episode e
PLANNER_SWEEP = 88_888  # run/sweep.py planner sweeps: seed s, episode e
OPEN_LOOP = 555_555  # run/sweep.py: Fig. 6b's unseen trajectory
BASELINE_EVAL = 55_555  # baselines: the final policies' episodes, BASELINE_EVAL + seed


def run_keys(seed: int, runs: int):
    """(runs, 2): the keys of runs 0 .. runs-1 from base `seed`: the same for every setting of a
    sweep (common random numbers) and for a host robot's run, so MJX run k and PyBullet run k
    start alike."""
    return jax.vmap(lambda s: jax.random.fold_in(jax.random.PRNGKey(seed), s))(jnp.arange(runs))


def stream(seed: int, name: int):
    """The base key of a named evaluation stream."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), name)
