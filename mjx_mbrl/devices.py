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

    def jit(self, fn):
        """fn(*args) on one element -> a function of batched args returning batched results."""
        f = jax.jit(jax.vmap(fn), in_shardings=self.sharding, out_shardings=self.sharding)
        return lambda *args: jax.tree.map(lambda x: x[: self.size], f(*self.place(args)))

    def place(self, tree):
        """Pad the batch axis to the device multiple and shard it."""
        extra = self.padded - self.size

        def pad(x):
            x = jnp.asarray(x)
            return jnp.concatenate([x, jnp.repeat(x[-1:], extra, 0)]) if extra else x
        return jax.device_put(jax.tree.map(pad, tree), self.sharding)
