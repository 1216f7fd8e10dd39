"""On-device replay buffer of whole episodes; pure functions, so it lives inside jit and vmap.

Episode e holds observations obs[e, 0..T] (obs[e, 0] is the reset observation) and actions
actions[e, 0..T-1]; length[e] is the number of valid transitions: an episode that ends in a fall
after step k has length k (the falling transition counts, the frozen steps after it do not).
A window of n transitions starting at t needs t + n <= length[e], so it never crosses an episode's
end or a fall. The robot's observation history at step t is obs[e, max(t - H + 1, 0) .. t], the
reset observation repeated where the episode has no earlier one (as `Robot.reset` fills it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.core.obs import history_at


@struct.dataclass
class Buffer:
    obs: jax.Array  # (capacity, T + 1, obs_dim)
    actions: jax.Array  # (capacity, T, act_dim)
    length: jax.Array  # (capacity,) int32 valid transitions per episode
    count: jax.Array  # () int32 episodes added so far (slot = count % capacity)

    @property
    def capacity(self) -> int:
        return self.obs.shape[0]

    @property
    def max_steps(self) -> int:
        return self.actions.shape[1]


def empty(capacity: int, max_steps: int, obs_dim: int, act_dim: int) -> Buffer:
    return Buffer(
        obs=jnp.zeros((capacity, max_steps + 1, obs_dim), jnp.float32),
        actions=jnp.zeros((capacity, max_steps, act_dim), jnp.float32),
        length=jnp.zeros((capacity,), jnp.int32),
        count=jnp.zeros((), jnp.int32))


def add_episode(buf: Buffer, obs, actions, length) -> Buffer:
    """obs: (T + 1, obs_dim), actions: (T, act_dim), length: () valid transitions. Overwrites the
    oldest episode once full."""
    slot = jnp.mod(buf.count, buf.capacity)
    return buf.replace(
        obs=buf.obs.at[slot].set(obs), actions=buf.actions.at[slot].set(actions),
        length=buf.length.at[slot].set(jnp.asarray(length, jnp.int32)), count=buf.count + 1)


def pair_actions(actions, delay: int):
    """Actions (T, A) as executed -> the action each observed transition answers to when the
    observations lag the state by `delay` control steps: row t is action t - delay (the first row
    before the episode's start; obs t..t+1 then show the reset state, whatever the action)."""
    if delay == 0:
        return actions
    return actions[jnp.maximum(jnp.arange(actions.shape[0]) - delay, 0)]


def episode_ids(buf: Buffer):
    """(capacity,) 0-based index, in order of addition, of the episode in each slot (-1 if empty)."""
    slots = jnp.arange(buf.capacity)
    newest = buf.count - 1
    ids = newest - jnp.mod(newest - slots, buf.capacity)
    return jnp.where(ids >= 0, ids, -1)


def own_weights(buf: Buffer, own, prior_weight: float):
    """(capacity,) sampling weights: 1 for the newest `own` episodes (those a run collected itself),
    `prior_weight` for the older ones (data it started with)."""
    return jnp.where(episode_ids(buf) >= buf.count - own, 1.0, prior_weight)


def split_mask(buf: Buffer, val_every: int, validation: bool):
    """Slots in the training (or validation) split: every val_every-th episode is validation."""
    ids = episode_ids(buf)
    is_val = jnp.mod(ids + 1, val_every) == 0
    return (ids >= 0) & (is_val if validation else ~is_val)


def window_counts(buf: Buffer, n, mask):
    """Number of valid n-step windows per slot (n may be traced)."""
    return jnp.where(mask, jnp.maximum(buf.length - n + 1, 0), 0)


def sample_windows(buf: Buffer, key, batch: int, n: int, history: int, mask, active=None, weights=None):
    """Uniform over all valid `active`-step windows of the masked slots (active: traced, <= n,
    default n), returned padded to n steps; `weights` (capacity,) > 0, if given, scales each
    slot's windows' probability.

    Returns (hist0 (B, history, D), actions (B, n, A), obs (B, n + 1, D)), obs[:, 0] == hist0[:, -1],
    and valid (B,) bool, all False when the masked slots hold no window. Steps past `active` are
    padding (indices clamped to the episode's storage) for the caller to mask; the draw itself
    depends on `active` only, so it equals the unpadded draw of an `active`-step window."""
    active = n if active is None else active
    counts = window_counts(buf, active, mask)
    total = jnp.sum(counts)
    k_ep, k_t = jax.random.split(key)
    logits = jnp.where(counts > 0, jnp.log(jnp.maximum(counts, 1).astype(jnp.float32)), -jnp.inf)
    if weights is not None:
        logits = logits + jnp.log(weights)
    logits = jnp.where(total > 0, logits, 0.0)
    ep = jax.random.categorical(k_ep, logits, shape=(batch,))
    t = jnp.floor(jax.random.uniform(k_t, (batch,)) * counts[ep]).astype(jnp.int32)
    t = jnp.clip(t, 0, jnp.maximum(counts[ep] - 1, 0))
    T = buf.max_steps

    def one(e, t0):  # each array indexed at (episode, rows) at once: only the window's rows are read
        hist = buf.obs[e, jnp.maximum(t0 - history + 1 + jnp.arange(history), 0)]
        acts = buf.actions[e, jnp.minimum(t0 + jnp.arange(n), T - 1)]
        obs = buf.obs[e, jnp.minimum(t0 + jnp.arange(n + 1), T)]
        return hist, acts, obs

    hist, acts, obs = jax.vmap(one)(ep, t)
    return hist, acts, obs, (counts[ep] > 0) & (total > 0)


def transitions(buf: Buffer, history: int, mask):
    """Every transition slot as (history (N, H, D), action (N, A), next_obs (N, D), valid (N,)),
    N = capacity * T; for statistics over the data."""
    T = buf.max_steps
    ts = jnp.arange(T)

    def per_episode(ob, acts, length, m):
        hist = jax.vmap(lambda t: history_at(ob, t, history))(ts)
        return hist, acts, ob[1:], (ts < length) & m

    h, a, nxt, v = jax.vmap(per_episode)(buf.obs, buf.actions, buf.length, mask)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])
    return flat(h), flat(a), flat(nxt), flat(v)
