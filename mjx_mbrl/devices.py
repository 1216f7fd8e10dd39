"""Device mesh and batching: a batch of independent runs (seeds, or a sweep's settings x seeds)
split over all local devices, with results that do not depend on the device count."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def mesh():
    """A 1-D mesh over all local devices: the batch axis (seeds, or settings x seeds) is split."""
    from jax.sharding import Mesh

    return Mesh(np.array(jax.local_devices()), ("batch",))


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
        """Pad the batch axis to the device multiple and shard it."""
        extra = self.padded - self.size

        def pad(x):
            x = jnp.asarray(x)
            return jnp.concatenate([x, jnp.repeat(x[-1:], extra, 0)]) if extra else x
        return jax.device_put(jax.tree.map(pad, tree), self.sharding)


class Phase:
    """A jitted batched function that can be compiled ahead, in a background thread, while
    another runs on the device (XLA compiles outside the GIL): `compile_ahead(pool, *args)` with
    arguments of the shapes it will get, then call it as usual."""

    def __init__(self, batch: Batch, f):
        self.batch, self.f, self.ahead = batch, f, None

    def compile_ahead(self, pool, *args) -> None:
        specs = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding),
                             self.batch.place(args))
        self.ahead = pool.submit(lambda: self.f.lower(*specs).compile())

    def __call__(self, *args):
        placed = self.batch.place(args)
        out = self.ahead.result()(*placed) if self.ahead is not None else self.f(*placed)
        return jax.tree.map(lambda x: x[: self.batch.size], out)
