"""The Brax learners' configuration (the paper's Fig. 7 baselines), owned by the baselines: PPO and
SAC sections in a `Learners` pair, their presets, and `--set ppo.FIELD=...` / `sac.FIELD=...`
overrides split from the robot's. A policy checkpoint records its learner's section (in its
meta's ident); a model checkpoint carries none of it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from mjx_mbrl.core import overrides
from mjx_mbrl.core.errors import ConfigError


@dataclass(frozen=True)
class PPOConfig:
    """Brax PPO (brax.training.agents.ppo), the paper's Fig. 7 baseline. Defaults: MuJoCo
    Playground's locomotion settings, but discounting 0.99 so that the discount horizon
    (~100 steps = 0.6 s at 6 ms) matches theirs (0.97 at 20 ms)."""

    num_envs: int = 8192
    batch_size: int = 256
    num_minibatches: int = 32
    unroll_length: int = 20
    num_updates_per_batch: int = 4
    discounting: float = 0.99
    learning_rate: float = 3e-4
    entropy_cost: float = 1e-2
    clipping_epsilon: float = 0.2
    gae_lambda: float = 0.95
    max_grad_norm: float = 1.0
    reward_scaling: float = 1.0
    policy_hidden: tuple[int, ...] = (128, 128, 128, 128)
    value_hidden: tuple[int, ...] = (256, 256, 256, 256, 256)
    num_evals: int = 20  # evaluations over the run (one metrics row each)
    num_eval_envs: int = 128  # episodes per evaluation

    algo: ClassVar[str] = "ppo"
    one_batch: ClassVar[str] = "ppo.batch_size x ppo.unroll_length x ppo.num_minibatches"

    @property
    def steps_per_batch(self) -> int:
        """Environment steps of one PPO training step."""
        return self.batch_size * self.unroll_length * self.num_minibatches

    @property
    def min_steps(self) -> int:
        """Environment steps of one training batch: fewer trains nothing."""
        return self.steps_per_batch

    def check(self) -> None:
        _check_learner("ppo", self)
        if (self.batch_size * self.num_minibatches) % self.num_envs:
            raise ConfigError(f"ppo.batch_size x ppo.num_minibatches ({self.batch_size * self.num_minibatches}) "
                              f"must be a multiple of ppo.num_envs ({self.num_envs})")


@dataclass(frozen=True)
class SACConfig:
    """Brax SAC (brax.training.agents.sac), the paper's other Fig. 7 baseline. Defaults close to
    MuJoCo Playground's DM Control settings, discounting as for PPO."""

    num_envs: int = 128
    batch_size: int = 512
    grad_updates_per_step: int = 16  # per actor step of num_envs env steps (1/8 update per env step)
    discounting: float = 0.99
    learning_rate: float = 1e-3
    tau: float = 0.005
    reward_scaling: float = 1.0
    min_replay_size: int = 8192
    max_replay_size: int = 1_000_000
    hidden: tuple[int, ...] = (256, 256)
    num_evals: int = 20
    num_eval_envs: int = 128

    algo: ClassVar[str] = "sac"
    one_batch: ClassVar[str] = "sac.min_replay_size + sac.num_envs"

    @property
    def min_steps(self) -> int:
        """Environment steps of one training batch: fewer trains nothing."""
        return self.min_replay_size + self.num_envs

    def check(self) -> None:
        _check_learner("sac", self)
        if self.min_replay_size >= self.max_replay_size:
            raise ConfigError(f"sac.min_replay_size ({self.min_replay_size}) must be below "
                              f"sac.max_replay_size ({self.max_replay_size})")


def _check_learner(section: str, sub) -> None:
    """A Brax learner's section: positive sizes and rates, discounting in (0, 1)."""
    for f in dataclasses.fields(sub):
        value = getattr(sub, f.name)
        if isinstance(value, tuple):
            if not value or not all(isinstance(h, int) and h > 0 for h in value):
                raise ConfigError(f"{section}.{f.name} must be positive integers, got {value}")
        elif (f.name != "min_replay_size" or value < 0) and not value > 0:
            raise ConfigError(f"{section}.{f.name} must be positive, got {value}")
    if not sub.discounting < 1.0:
        raise ConfigError(f"{section}.discounting must lie in (0, 1), got {sub.discounting}")


@dataclass(frozen=True)
class Learners:
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)

    def of(self, algo: str):
        """The section of `algo` ("ppo" or "sac")."""
        if algo not in SECTIONS:
            raise ConfigError(f"--algo: unknown {algo!r}; known: {', '.join(SECTIONS)}")
        return getattr(self, algo)

    def validate(self) -> "Learners":
        self.ppo.check()
        self.sac.check()
        return self


SECTIONS = tuple(f.name for f in dataclasses.fields(Learners))
SECTION_OF = {"ppo": PPOConfig, "sac": SACConfig}
Learner = PPOConfig | SACConfig  # one algorithm's section

# each preset's changes to the defaults (the robot's presets without an entry use the defaults)
PRESETS = {"smoke": {"ppo": dict(num_envs=4, batch_size=4, num_minibatches=2, unroll_length=5, num_updates_per_batch=1,
                                 policy_hidden=(16,), value_hidden=(16,), num_evals=2, num_eval_envs=2),
                     "sac": dict(num_envs=4, batch_size=8, grad_updates_per_step=1, min_replay_size=16,
                                 max_replay_size=4096, hidden=(16,), num_evals=2, num_eval_envs=2)}}


def split_sets(assignments: list[str]) -> tuple[list[str], list[str]]:
    """--set strings as (the robot's config's, the learners')."""
    mine = [a for a in assignments if a.partition(".")[0] in SECTIONS]
    return [a for a in assignments if a not in mine], mine


def learners(preset: str, assignments: list[str] = ()) -> Learners:
    """The learners of a preset with "ppo.FIELD=value" / "sac.FIELD=value" strings applied, validated."""
    base = Learners()
    changes = PRESETS.get(preset, {})
    base = dataclasses.replace(base, **{s: dataclasses.replace(getattr(base, s), **f) for s, f in changes.items()})
    return overrides.apply(base, list(assignments)).validate()

