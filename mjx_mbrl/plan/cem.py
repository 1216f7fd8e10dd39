"""Cross-entropy method with time-correlated sampling noise (paper Sec. 3.2, Eq. 3-4).

The planner knows nothing of the robot: `CEM` takes a step function, a reward function and action
bounds; `CEM.plan` a start state, a `PlannerState` (warm start, spread, key) and the knobs.

Sweeps vary gamma, the horizon and the iteration count inside one compiled graph: `Knobs` carries
them as traced values, while CEMConfig.horizon and CEMConfig.iterations fix the array sizes. A
horizon H below the size pads the plan (steps >= H earn no reward and are overwritten by the warm
start); iterations beyond the knob leave the distribution unchanged. Noise is drawn time-major, so
the first H steps of a padded draw equal an unpadded H-step draw: a padded plan equals the plan
made at its own size.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.core.config import CEMConfig
from mjx_mbrl.core.rollout import rollout


@struct.dataclass
class Knobs:
    """Traced planner settings (vmappable): each at most its CEMConfig size."""

    gamma: jax.Array  # () float32, Eq. 3
    horizon: jax.Array  # () int32 planned steps that earn reward, <= CEMConfig.horizon
    iterations: jax.Array  # () int32 <= CEMConfig.iterations


def knobs(ccfg: CEMConfig) -> Knobs:
    """The config's own values (built once at the top: runner, sweep, tests)."""
    return Knobs(jnp.float32(ccfg.gamma), jnp.int32(ccfg.horizon), jnp.int32(ccfg.iterations))


def raw_draw(key, shape):
    """The N(0, 1) draw under `correlated_noise(key, shape, .)`, time first: (H, ..., A)."""
    shape = tuple(shape)
    return jax.random.normal(key, (shape[-2],) + shape[:-2] + shape[-1:])


def correlated_noise(key, shape, gamma):
    """Samples (..., H, A) with n_1 = u_1, n_t = gamma n_{t-1} + sqrt(1 - gamma^2) u_t, u ~ N(0, 1):
    each marginal is N(0, 1) and the lag-1 autocorrelation is gamma (Eq. 3). The draw is made time
    first, so its first h steps do not depend on H."""
    u = raw_draw(key, shape)
    scale = jnp.sqrt(1.0 - gamma**2)

    def body(prev, u_t):
        n_t = gamma * prev + scale * u_t
        return n_t, n_t

    _, rest = jax.lax.scan(body, u[0], u[1:])
    return jnp.moveaxis(jnp.concatenate([u[:1], rest], 0), 0, -2)


@struct.dataclass
class CEMResult:
    mean: jax.Array  # (H, A) the plan: the elite mean of the last iteration
    std: jax.Array  # (H, A)
    best: jax.Array  # (H, A) the best sample seen
    best_return: jax.Array  # ()
    elite_returns: jax.Array  # (iterations,) mean elite return per iteration; NaN past the knob's


def sequence_return(step: Callable, reward: Callable, state, actions, unroll: int = 1, horizon=None):
    """Sum of reward(next state, action) along a rollout of `actions` (H, A) from `state`, over
    the first `horizon` steps (all if None)."""
    _, r = rollout(step, state, actions, reward, unroll)
    if horizon is None:
        return jnp.sum(r)
    return jnp.sum(jnp.where(jnp.arange(r.shape[0]) < horizon, r, 0.0))


@struct.dataclass
class PlannerState:
    """Where the next plan starts: the sampling distribution and the planner's own key stream."""

    mean: jax.Array  # (H, A) warm start
    std: jax.Array  # (H, A)
    key: jax.Array  # plan c draws its key as fold_in(key, c)
    count: jax.Array  # () int32 plans made so far


@struct.dataclass
class CEM:
    """The planner, in the style of Hydrax's controllers: sizes as attributes, a pytree state,
    `init` / `plan`. `step(state, action) -> state` and `reward(state, action) -> ()` define the
    problem; actions are clipped to [low, high]. `batch_rollout(state, samples (P, H, A))`, if
    given, replaces the P scans of `step` by one call returning the states after each step (leaves
    (P, H, ...)), e.g. the fused model rollout of `fused.model_rollout`. `sample_rollout(state, mu,
    sigma, u, gamma, low, high)`, if given, also draws an iteration's samples from its raw draw u
    (H, P, A) and returns (samples (P, H, A), states), e.g. `fused.model_sampler` (one kernel).
    `whole_plan(planner, ps, state, u, knobs)`, if given, replaces the whole loop of iterations:
    from every iteration's raw draw u (iterations, H, P, A) it returns (mean, std, best, best
    return, elite returns) as the loop would, e.g. `fused_plan.model_planner` (one kernel a plan)."""

    config: CEMConfig = struct.field(pytree_node=False)
    step: Callable = struct.field(pytree_node=False)
    reward: Callable = struct.field(pytree_node=False)
    low: jax.Array = None  # (A,)
    high: jax.Array = None
    batch_rollout: Callable | None = struct.field(pytree_node=False, default=None)
    sample_rollout: Callable | None = struct.field(pytree_node=False, default=None)
    whole_plan: Callable | None = struct.field(pytree_node=False, default=None)

    @property
    def horizon(self) -> int:
        return self.config.horizon

    @property
    def population(self) -> int:
        return self.config.population

    @property
    def iterations(self) -> int:
        return self.config.iterations

    @property
    def floor(self) -> jax.Array:
        """(A,) the least std of the sampling distribution: min_std of each action's half range."""
        return self.config.min_std * (0.5 * (self.high - self.low))

    def _std0(self, mean):
        return jnp.broadcast_to(self.config.init_std * (0.5 * (self.high - self.low)), mean.shape)

    def init(self, mean, key) -> PlannerState:
        """The first plan's start: warm start `mean` (H, A), the initial spread, `key`."""
        return PlannerState(mean, self._std0(mean), key, jnp.zeros((), jnp.int32))

    def plan(self, ps: PlannerState, state, knobs: Knobs) -> tuple[PlannerState, CEMResult]:
        """Maximise the return of an H-step action sequence from `state`: samples
        a_t = mu_t + sigma_t n_t with time-correlated n (Eq. 3-4), clipped to the bounds; `knobs` sets
        gamma, the rewarded horizon and the iterations run; iteration i of this plan draws its key
        as split(fold_in(ps.key, ps.count), iterations)[i]. Returns the state after it (the plan
        as its mean) and the result."""
        c, low, high, floor = self.config, self.low, self.high, self.floor

        def total(states, samples):
            r = jax.vmap(jax.vmap(self.reward))(states, samples)
            return jnp.sum(jnp.where(jnp.arange(r.shape[1]) < knobs.horizon, r, 0.0), axis=1)

        if self.batch_rollout is None:
            evaluate = jax.vmap(lambda a: sequence_return(self.step, self.reward, state, a, c.unroll, knobs.horizon))
        else:
            evaluate = lambda samples: total(self.batch_rollout(state, samples), samples)

        def draw(mu, sigma, noise):  # -> (samples, returns); noise: this iteration's (see below)
            if self.sample_rollout is not None:
                samples, states = self.sample_rollout(state, mu, sigma, noise, knobs.gamma, low, high)
                return samples, total(states, samples)
            samples = jnp.clip(mu + sigma * noise, low, high)
            return samples, evaluate(samples)

        def iteration(carry, x):
            i, noise = x
            mu, sigma, best, best_r = carry
            samples, returns = draw(mu, sigma, noise)
            top, idx = jax.lax.top_k(returns, c.elites)
            elite = samples[idx]
            better = top[0] > best_r
            new = (elite.mean(0), jnp.maximum(elite.std(0), floor), jnp.where(better, elite[0], best),
                   jnp.where(better, top[0], best_r))
            active = i < knobs.iterations
            carry = jax.tree.map(lambda a, b: jnp.where(active, a, b), new, carry)
            return carry, jnp.where(active, jnp.mean(top), jnp.nan)

        # every iteration's noise in one scan over time (elementwise, so each draw is what it would
        # be alone): H dependent steps per plan, not per iteration; a sample_rollout or whole_plan
        # gets the raw draw of correlated_noise instead and runs the recurrence itself
        keys = jax.random.split(jax.random.fold_in(ps.key, ps.count), c.iterations)
        raw = self.sample_rollout is not None or self.whole_plan is not None
        draw_noise = raw_draw if raw else lambda k, shape: correlated_noise(k, shape, knobs.gamma)
        noise = jax.vmap(lambda k: draw_noise(k, (c.population,) + ps.mean.shape))(keys)
        if self.whole_plan is not None:  # the scan below in one call, from the same draws
            mu, sigma, best, best_r, elite_returns = self.whole_plan(self, ps, state, noise, knobs)
        else:
            (mu, sigma, best, best_r), elite_returns = jax.lax.scan(
                iteration, (ps.mean, ps.std, ps.mean, -jnp.inf), (jnp.arange(c.iterations), noise))
        return ps.replace(mean=mu, std=sigma, count=ps.count + 1), CEMResult(mu, sigma, best, best_r, elite_returns)

    def warm_start(self, ps: PlannerState, k: int, horizon) -> PlannerState:
        """The next plan's start, k steps later: the plan shifted (`shift`), the spread reset."""
        return ps.replace(mean=shift(ps.mean, k, horizon), std=self._std0(ps.mean))


def shift(mean, k: int, horizon=None):
    """Warm start: drop the first k steps of a plan (H, A) and repeat its last action, the one at
    horizon - 1 (default H - 1); steps from `horizon` on are padding and repeat it too."""
    last = mean.shape[0] - 1 if horizon is None else horizon - 1
    return mean[jnp.minimum(jnp.arange(mean.shape[0]) + k, last)]
