"""Device mesh and batching: a batch of independent runs (seeds, or a sweep's settings x seeds)
split over all devices, with results that do not depend on the device count.

One process drives its local devices; under `jax.distributed` (`initialize`: one process per host
or per GPU, e.g. under SLURM) the mesh spans every process's devices, each process runs the same
program on its share of the batch, and process 0 alone writes files (`is_primary`).
"""

from __future__ import annotations

import itertools
import os

import jax
import jax.numpy as jnp
import numpy as np
from mjx_mbrl.core.errors import ConfigError

ENV = {"coordinator": "MJX_MBRL_COORDINATOR", "num_processes": "MJX_MBRL_NUM_PROCESSES",
       "process_id": "MJX_MBRL_PROCESS_ID"}


def initialize(coordinator: str | None = None, num_processes: int | None = None, process_id: int | None = None,
               auto: bool = False) -> bool:
    """Join a multi-process run (jax.distributed) before anything touches a device. Explicit
    arguments, else the MJX_MBRL_COORDINATOR / _NUM_PROCESSES / _PROCESS_ID environment, else
    (auto, or MJX_MBRL_DISTRIBUTED=1) what JAX detects from the launcher (SLURM, Open MPI, ...).
    Returns whether it joined one. CPU processes exchange data through gloo."""
    coordinator = coordinator or os.environ.get(ENV["coordinator"])
    if num_processes is None and os.environ.get(ENV["num_processes"]):
        num_processes = int(os.environ[ENV["num_processes"]])
    if process_id is None and os.environ.get(ENV["process_id"]):
        process_id = int(os.environ[ENV["process_id"]])
    auto = auto or os.environ.get("MJX_MBRL_DISTRIBUTED", "") not in ("", "0")
    if coordinator is None and not auto:
        if num_processes is not None or process_id is not None:
            raise ValueError("a multi-process run needs the coordinator's address (--coordinator HOST:PORT)")
        return False
    if coordinator is not None and (num_processes is None or process_id is None):
        raise ValueError("--coordinator needs --num-processes and --process-id (or their MJX_MBRL_* variables)")
    if num_processes is not None and not 0 <= (process_id or 0) < num_processes:
        raise ValueError(f"--process-id must lie in 0..{num_processes - 1} (--num-processes {num_processes}), "
                         f"got {process_id}")
    if jax.distributed.is_initialized():
        return True
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        # a loaded machine (or a process busy writing results) can keep the others waiting for
        # minutes at start-up and at the shutdown barrier, and starve a process's heartbeats: 15
        # minutes each (10 for a missed heartbeat) before the coordinator gives a process up
        jax.distributed.initialize(coordinator, num_processes, process_id, initialization_timeout=900,
                                   heartbeat_timeout_seconds=600, shutdown_timeout_seconds=900)
    except (ValueError, RuntimeError) as e:
        how = "" if coordinator else " (--distributed found no cluster launcher: run it under srun or mpirun, or " \
                                     "give --coordinator, --num-processes and --process-id)"
        raise ValueError(f"could not join the other processes: {str(e).splitlines()[0]}{how}") from None
    return True


def is_primary() -> bool:
    """The process that writes results, plots and progress (process 0; the only one without jax.distributed)."""
    return jax.process_index() == 0


def run_bytes(cfg, runs: int, episodes: int | None = None) -> dict[str, int]:
    """An estimate of the device bytes a batch of `runs` learning runs (seeds, or settings x seeds)
    holds at once, float32, by part: the episode buffers, a phase's episodes (`episodes` per run
    vmapped; default the config's explore / collect batch) and the planner batch of those episodes
    (the noise of every CEM iteration, drawn up front, and one iteration's rollout states). XLA's
    temporaries come on top."""
    obs, act, qpos, f = 18, 12, 15, 4  # observation, action; qpos: at least the base's 7 and 8 motors
    steps = cfg.episode_steps
    e = episodes or max(cfg.explore.episodes, cfg.loop.episodes_per_round, 1)
    c = cfg.cem
    noise = 2 * c.iterations * c.population * c.horizon * act  # the raw draw and the correlated one
    states = c.population * c.horizon * (cfg.state_frames * obs + act)
    return {"buffer": runs * cfg.buffer.capacity * ((steps + 1) * obs + steps * act) * f,
            "episodes": runs * e * (steps + 1) * (2 * obs + act + qpos) * f,
            "planner": runs * e * (noise + states) * f}


SHRINK = {"buffer": "buffer.capacity or task.episode_time", "episodes": "task.episode_time or loop.episodes_per_round",
          "planner": "cem.population, cem.horizon or cem.iterations"}


def memory() -> tuple[int, str]:
    """(bytes, what): the memory this process's devices have: on an accelerator the sum of their
    allocators' limits (memory_stats), on the CPU the machine's (or its cgroup's limit, if lower)."""
    stats = [d.memory_stats() for d in jax.local_devices()]
    if all(s and s.get("bytes_limit") for s in stats):
        return sum(s["bytes_limit"] for s in stats), f"the {jax.local_device_count()} {jax.devices()[0].platform.upper()}(s)' memory"
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    try:
        limit = open("/sys/fs/cgroup/memory.max").read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total, "this machine's memory"


def _size(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000
    return ""


def check_fits(need: dict[str, int], runs: str = "the seed count (--seeds)") -> None:
    """Refuse (ConfigError, one line) a batch whose `run_bytes` cannot fit this process's share
    (the batch is split over every process's devices) of its devices' memory, before any compile."""
    have, what = memory()
    share = sum(need.values()) * jax.local_device_count() // max(jax.device_count(), 1)
    if share > have:
        part = max(need, key=need.get)
        raise ConfigError(f"a run of these sizes needs about {_size(share)} of device memory ({part} "
                          f"{_size(need[part])}), more than the {_size(have)} of {what}: shrink {SHRINK[part]}, or {runs}")


_BARRIERS = itertools.count()  # every process passes the same barriers in the same order


def barrier(name: str, timeout_s: int = 900) -> None:
    """Wait for every process (nothing to wait for in a single process), through the coordination
    service with a generous timeout: not a device collective, whose first rendezvous gloo gives only
    30 s (a process still compiling, or writing the results, on a loaded machine takes longer)."""
    if jax.process_count() > 1:
        from jax._src import distributed

        distributed.global_state.client.wait_at_barrier(f"mjx_mbrl/{name}/{next(_BARRIERS)}", timeout_s * 1000)


def host(tree):
    """Numpy copies of a tree of arrays on every process: arrays sharded over other processes'
    devices are gathered (every process must call this for them)."""
    from jax.experimental import multihost_utils

    def get(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable and not x.is_fully_replicated:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)
    return jax.tree.map(get, tree)


def mesh():
    """A 1-D mesh over all devices (of every process): the batch axis (seeds, or settings x seeds)
    is split."""
    from jax.sharding import Mesh

    return Mesh(np.array(jax.devices()), ("batch",))


class Batch:
    """Runs a vmapped function over a batch axis sharded across the local devices: the batch is
    padded to a multiple of the device count (with copies of its last element) on the way in and
    cut back on the way out, so results do not depend on the device count."""

    def __init__(self, size: int):
        from jax.sharding import NamedSharding, PartitionSpec

        self.size = size
        self.mesh = mesh()
        self.sharding = NamedSharding(self.mesh, PartitionSpec("batch"))
        self.padded = -(-size // self.mesh.size) * self.mesh.size

    def jit(self, fn) -> "Phase":
        """fn(*args) on one element -> a function of batched args returning batched results."""
        return Phase(self, jax.jit(jax.vmap(fn), in_shardings=self.sharding, out_shardings=self.sharding))

    def place(self, tree):
        """Pad the batch axis to the device multiple (with copies of the last run) and shard it.
        With several processes, arrays sharded over them are padded on the devices, and host
        values or a process's local arrays (the same values in every process) from the host."""
        extra = self.padded - self.size

        def pad(x, xp):
            return xp.concatenate([x, xp.repeat(x[-1:], extra, 0)]) if extra else x
        if jax.process_count() == 1:
            return jax.device_put(jax.tree.map(lambda x: pad(jnp.asarray(x), jnp), tree), self.sharding)
        leaves, treedef = jax.tree.flatten(tree)
        spread = [i for i, x in enumerate(leaves) if isinstance(x, jax.Array) and not x.is_fully_addressable]
        out = [None if i in spread else jax.device_put(pad(np.asarray(x), np), self.sharding)
               for i, x in enumerate(leaves)]
        if spread:
            if not hasattr(self, "_pad"):
                self._pad = jax.jit(lambda xs: [pad(x, jnp) for x in xs], out_shardings=self.sharding)
            for i, x in zip(spread, self._pad([leaves[i] for i in spread])):
                out[i] = x
        return jax.tree.unflatten(treedef, out)

    def cut(self, tree):
        """The batch's own runs (the padding cut off); with several processes, replicated on
        every device, so that every process can read them."""
        if jax.process_count() == 1:
            return jax.tree.map(lambda x: x[: self.size], tree)
        if not hasattr(self, "_cut"):
            from jax.sharding import NamedSharding, PartitionSpec

            self._cut = jax.jit(lambda t: jax.tree.map(lambda x: x[: self.size], t),
                                out_shardings=NamedSharding(self.mesh, PartitionSpec()))
        return self._cut(tree)

    def stored(self, tree):
        """What a checkpoint holds of a batch of runs: with several processes, the padded batch
        sharded over them (each process writes its share); else the runs themselves."""
        return tree if jax.process_count() == 1 else self.place(tree)

    def meta(self) -> dict:
        return {"batch": {"size": self.size, "stored": self.padded if jax.process_count() > 1 else self.size}}


class Phase:
    """A jitted batched function that can be compiled ahead, in a background thread, while
    another runs on the device (XLA compiles outside the GIL): `compile_ahead(pool, *args)` with
    arguments of the shapes it will get, then call it as usual."""

    def __init__(self, batch: Batch, f):
        self.batch, self.f, self.ahead, self.compiled = batch, f, None, None

    def _compile(self, placed):
        specs = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), placed)
        return self.f.lower(*specs).compile()

    def compile_ahead(self, pool, *args) -> None:
        self.ahead = pool.submit(self._compile, self.batch.place(args))

    def __call__(self, *args):
        if jax.process_count() > 1:
            # every process here (process 0 may still have been writing results), then compiled
            # everywhere, before any process enters the phase's collectives
            barrier("phase")
            placed = self.batch.place(args)
            if self.compiled is None:
                self.compiled = self.ahead.result() if self.ahead is not None else self._compile(placed)
            barrier("compiled")
            return self.batch.cut(self.compiled(*placed))
        placed = self.batch.place(args)
        out = self.ahead.result()(*placed) if self.ahead is not None else self.f(*placed)
        return self.batch.cut(out)
