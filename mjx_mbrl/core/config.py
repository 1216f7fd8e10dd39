"""Frozen configuration: the defaults are the paper's numbers; the presets (`paper()`, `smoke()` for
tests, ...) are their changes to them, in presets.py.

Every field that can be wrong is checked by `validate()` (each section's `check()`, then the
ranges across sections), which raises `ConfigError` with a one-line message naming the field,
before anything is compiled. Serialising and `--set` overrides: overrides.py.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from mjx_mbrl.core import overrides, presets, tasks
from mjx_mbrl.core.errors import ConfigError  # noqa: F401  (re-exported: callers import it from here)


def _asset() -> Path:
    """assets/minitaur.xml in a source checkout (editable install), else where the wheel put it."""
    here = Path(__file__).resolve().parents[2] / "assets" / "minitaur.xml"
    installed = Path(sys.prefix) / "share" / "mjx_mbrl" / "assets" / "minitaur.xml"
    return here if here.is_file() or not installed.is_file() else installed


ASSET = _asset()


@dataclass(frozen=True)
class TGConfig:
    """Open-loop trajectory generator (paper Sec. 4). Leg order: fl, bl, fr, br."""

    center_extension: float = 0.5  # c_e: leg extension at the TG's rest (upper links horizontal)
    stance_amplitude: float = -0.02  # a_stance (PyBullet TG default)
    lift_amplitude: float = 0.9  # a_lift (PyBullet TG default)
    stance_phase: float = math.pi  # phi_stance: stance takes this much of the 2 pi cycle
    frequency: float = 2.0  # Hz; the nominal phase rate is 2 pi * frequency
    # Initial phase, fraction of a cycle: an in-place trot (diagonal pairs together). PyBullet's TG
    # starts a walk (0, 0.25, 0.5, 0.75); the trot puts every leg at c_e when the rates are zero,
    # so the TG's rest pose is a four-legged stand. The planner sets the rates, hence the gait.
    phase_offsets: tuple[float, ...] = (0.0, 0.5, 0.5, 0.0)
    # False: the planner commands the leg pose directly (the paper's "without TG"; see tg.py)
    enabled: bool = True

    @property
    def nominal_rate(self) -> float:
        return 2.0 * math.pi * self.frequency

    def check(self) -> None:
        if not 0.0 < self.stance_phase < 2.0 * math.pi:
            raise ConfigError(f"tg.stance_phase must lie in (0, 2 pi), got {self.stance_phase}")
        if len(self.phase_offsets) != 4:
            raise ConfigError(f"tg.phase_offsets needs 4 values (fl, bl, fr, br), got {len(self.phase_offsets)}")


@dataclass(frozen=True)
class RobotConfig:
    """MJX Minitaur and its action space."""

    xml_path: str = str(ASSET)
    control_dt: float = 0.006  # paper: 6 ms control step
    history: int = 4  # observations stacked for the model input
    # Leg-space command limits (swing s, extension e; see legs.py): keep the five-bar away from its
    # singular poses and the motor angles inside the joint range.
    swing_limit: float = 0.6
    extension_min: float = -0.5
    extension_max: float = 1.5
    # Action bounds: residuals added to the TG output, and phase rates (rad/s).
    swing_residual: float = 0.6
    extension_residual: float = 0.5
    max_phase_rate: float = 2.0 * math.pi * 4.0
    # Randomised initial state (uniform half-widths).
    init_yaw: float = 0.05
    init_motor: float = 0.02
    init_phase: float = 0.05
    init_drop: float = 0.005  # the base starts up to this far above touching the floor
    # Fall detection.
    fall_angle: float = 0.8  # |roll| or |pitch| above this (rad)
    fall_height: float = 0.09  # base height below this (m)

    def check(self) -> None:
        for name in ("control_dt", "history", "swing_limit", "max_phase_rate", "fall_angle"):
            _positive(f"robot.{name}", getattr(self, name))
        if not self.extension_min < self.extension_max:
            raise ConfigError(f"robot.extension_min ({self.extension_min}) must be below robot.extension_max "
                              f"({self.extension_max})")
        if not Path(self.xml_path).is_file():
            raise ConfigError(f"robot.xml_path: no such file: {self.xml_path}")


@dataclass(frozen=True)
class TaskConfig:
    """Speed-profile task (paper Sec. 5.1)."""

    name: str = "forward"  # see tasks.py: forward, backward, turn_left, turn_right, speed:<v>
    top_speed: float = 0.66  # m/s
    ramp_time: float = 3.0  # s
    episode_time: float = 7.5  # s
    backward_speed: float = -0.3  # m/s, the backward task's target
    yaw_rate: float = 15.0  # deg/s, the turning tasks' target magnitude
    yaw_rate_weight: float = 0.001  # per deg/s of yaw-rate error (paper Sec. 5.3)
    heading_weight: float = 0.005  # per deg of heading error (the *_heading turning tasks)
    # the unit of yaw in the forward/backward reward's -0.001 |yaw| term: the paper does not say;
    # rad here (the observation's unit), deg as its turning reward's yaw rate is in deg/s
    yaw_unit: str = "rad"
    # the turning reward's yaw rate by finite difference over this many control steps (the paper
    # does not say over what interval); 1: the last two observations; 83 (~0.5 s): one gait cycle at 2 Hz
    yaw_rate_window: int = 1

    def check(self) -> None:
        tasks.get(self.name)  # raises ConfigError naming task.name
        _positive("task.yaw_rate_window", self.yaw_rate_window)
        if self.yaw_unit not in ("rad", "deg"):
            raise ConfigError(f"task.yaw_unit must be rad or deg, got {self.yaw_unit!r}")
        _positive("task.episode_time", self.episode_time)
        _positive("task.ramp_time", self.ramp_time)


@dataclass(frozen=True)
class ModelConfig:
    """Learned dynamics model and its training (paper Sec. 3.1)."""

    hidden: tuple[int, ...] = (256,)  # paper: one hidden layer of 256 tanh units
    activation: str = "tanh"
    multi_step: int = 20  # n in Eq. 2; 1 is the single-step loss (Eq. 1)
    learning_rate: float = 1e-3
    batch_size: int = 256
    epochs: int = 20  # per training phase; the best epoch on validation is kept
    steps_per_epoch: int = 100  # minibatch updates per epoch
    val_every: int = 5  # every val_every-th episode (1-based) is held out for validation
    val_windows: int = 512  # validation windows drawn per epoch (fixed draw)
    grad_clip: float = 10.0
    # control steps the learner takes its observations to lag the state (a sensor delay it knows):
    # each observed transition is paired with the action executed that many steps before it, and
    # the planner first rolls the observation forward through the last ones executed
    obs_delay: int = 0
    # for a run that starts from a prior model (--init-from): "all" retrains every weight and refits
    # the normaliser to the data; "last" keeps the prior's hidden layers and normaliser and retrains
    # only the output layer
    finetune: str = "all"
    # sampling weight of the episodes this run did not collect itself (a prior's, --prior-episodes)
    # against its own (1): below 1 a run's own episodes count more in each minibatch
    prior_weight: float = 1.0
    # members of an ensemble (PETS-style), each trained from its own initialisation on its own
    # minibatch draws; the planner plans through their mean prediction. 1: one network (the paper)
    ensemble: int = 1
    # number type of the network's matrix products in the training losses: "bfloat16"
    # multiplies bfloat16 inputs and weights with float32 accumulation (weights, optimiser, the
    # validation loss that picks the best epoch and the planner stay float32)
    train_dtype: str = "float32"
    # steps of the multi-step loss's recursion per loop iteration (scan unroll); the same sums
    loss_unroll: int = 1
    # how the multi-step loss rolls the model out: "step" runs Dynamics.step each step (the
    # reference); "carried" the planner's carried rollout (model/carried.py: the phases' and actions'
    # share of the first layer for all steps at once; one hidden layer); "fused" the carried
    # recursion as two Pallas kernels, forward and backward (model/fused_loss.py; meant for a GPU:
    # off one they run in Pallas' interpreter, slowly); the same sums within rounding
    loss_rollout: str = "step"

    def check(self) -> None:
        if self.train_dtype not in TRAIN_DTYPES:
            raise ConfigError(f"model.train_dtype: unknown {self.train_dtype!r}; known: {', '.join(TRAIN_DTYPES)}")
        if self.loss_rollout not in LOSS_ROLLOUTS:
            raise ConfigError(f"model.loss_rollout: unknown {self.loss_rollout!r}; known: {', '.join(LOSS_ROLLOUTS)}")
        if self.loss_rollout in ("carried", "fused") and len(self.hidden) != 1:
            raise ConfigError(f"model.loss_rollout={self.loss_rollout} runs models of one hidden layer; "
                              f"model.hidden is {self.hidden}")
        if self.finetune not in FINETUNE:
            raise ConfigError(f"model.finetune: unknown {self.finetune!r}; known: {', '.join(FINETUNE)}")
        if not 0.0 < self.prior_weight <= 1.0:
            raise ConfigError(f"model.prior_weight must be in (0, 1], got {self.prior_weight}")
        if not isinstance(self.obs_delay, int) or self.obs_delay < 0:
            raise ConfigError(f"model.obs_delay must be a whole number of control steps >= 0, got {self.obs_delay}")
        if not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise ConfigError(f"model.hidden must be positive integers, got {self.hidden}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(f"model.activation: unknown {self.activation!r}; known: {', '.join(ACTIVATIONS)}")
        for name in ("multi_step", "learning_rate", "batch_size", "epochs", "steps_per_epoch", "val_every",
                     "val_windows", "grad_clip", "ensemble", "loss_unroll"):
            _positive(f"model.{name}", getattr(self, name))


@dataclass(frozen=True)
class ExploreConfig:
    """Initial exploration: smooth random residuals and phase rates around the open-loop TG."""

    episodes: int = 3
    swing_std: float = 0.25
    extension_std: float = 0.15
    rate_std: float = 3.0  # rad/s around the TG's nominal rate
    gamma: float = 0.95  # time correlation of the noise (Eq. 3 with a slow filter)

    def check(self) -> None:
        if self.episodes < 0:  # 0: no exploration, for a run that starts from a prior model (--init-from)
            raise ConfigError(f"explore.episodes must be >= 0, got {self.episodes}")
        for name in ("swing_std", "extension_std", "rate_std"):
            if getattr(self, name) < 0:
                raise ConfigError(f"explore.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"explore.gamma must lie in [0, 1), got {self.gamma}")


SIM_IMPLS = ("auto", "jax", "warp")


@dataclass(frozen=True)
class SimConfig:
    """A rougher simulator than the ideal MJX robot (mjx_mbrl/sim/realism.py): all off by
    default. Ranges are (low, high) multipliers drawn uniformly per episode."""

    noise_vel: float = 0.0  # m/s: std of Gaussian noise on each base-velocity component
    noise_rpy: float = 0.0  # rad: on roll, pitch and yaw
    noise_motor: float = 0.0  # rad: on each motor angle
    obs_delay: int = 0  # control steps the observation lags the state (sweeps pad to the largest)
    motor_model: bool = False  # DC-motor torque-speed limits on the PD torque, at the physics rate
    voltage: float = 16.0  # V, the motors' supply (PyBullet's motor.py)
    resistance: float = 0.186  # ohm, winding
    torque_constant: float = 0.0954  # N m / A (also the back-EMF constant, V s / rad)
    friction: tuple[float, ...] = (1.0, 1.0)  # toe-floor friction multiplier
    base_mass: tuple[float, ...] = (1.0, 1.0)  # base (chassis) mass multiplier
    base_inertia: tuple[float, ...] = (1.0, 1.0)  # base inertia multiplier
    motor_strength: tuple[float, ...] = (1.0, 1.0)  # per-motor torque multiplier
    rough: bool = False  # take the rough path even with every option neutral (sweeps that vary them)
    # physics: MJX's JAX path, or MuJoCo Warp ("warp": needs warp-lang; ideal robot only); "auto":
    # Warp on a GPU where warp-lang is installed, for the ideal robot and the learning runs (which
    # size Warp's contact buffer for their batch), else JAX (sim.robot.physics_impl)
    impl: str = "auto"

    @property
    def enabled(self) -> bool:
        """Any option on: the robot then takes the rough path (realism.py)."""
        ranges = (self.friction, self.base_mass, self.base_inertia, self.motor_strength)
        return bool(self.rough or self.noise_vel or self.noise_rpy or self.noise_motor or self.obs_delay or self.motor_model
                    or any(tuple(r) != (1.0, 1.0) for r in ranges))

    def check(self) -> None:
        if self.impl not in SIM_IMPLS:
            raise ConfigError(f"sim.impl: unknown {self.impl!r}; known: {', '.join(SIM_IMPLS)}")
        if self.impl == "warp" and importlib.util.find_spec("warp") is None:
            raise ConfigError("sim.impl=warp needs the warp-lang package (pip install warp-lang), which is not installed")
        if self.impl == "warp" and self.enabled:
            raise ConfigError("sim.impl=warp runs the ideal robot only (the rough simulator changes the model per "
                              "episode); use sim.impl=jax with these sim.* options")
        for name in ("noise_vel", "noise_rpy", "noise_motor", "obs_delay"):
            if getattr(self, name) < 0:
                raise ConfigError(f"sim.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("voltage", "resistance", "torque_constant"):
            _positive(f"sim.{name}", getattr(self, name))
        for name in ("friction", "base_mass", "base_inertia", "motor_strength"):
            r = getattr(self, name)
            if len(r) != 2 or not 0.0 < r[0] <= r[1]:
                raise ConfigError(f"sim.{name} must be a range LOW,HIGH with 0 < LOW <= HIGH, got {r}")


@dataclass(frozen=True)
class CEMConfig:
    """Cross-entropy planner (paper Sec. 3.2)."""

    iterations: int = 5
    population: int = 400
    elites: int = 40
    horizon: int = 75  # control steps (450 ms)
    gamma: float = 0.5  # time correlation of the sampling noise (Eq. 3)
    init_std: float = 0.5  # initial std, as a fraction of each action's half range
    min_std: float = 0.02  # std floor, same units
    unroll: int = 1  # scan unrolling of the planning rollouts (a speed knob; results unchanged)
    # "xla": the model's step scanned per sample; "fused": mjx_mbrl.fused, one Pallas kernel per
    # block of samples on a GPU (the same packed step as an XLA scan elsewhere); "fused_sample": on
    # a GPU an iteration's sampling too in that kernel, the weights loaded once (elsewhere
    # as "fused"); "fused_plan": on a GPU the whole plan (every iteration's sampling, rollout,
    # rewards and elites) in one kernel a plan (plan/fused_plan.py; the tracking tasks only;
    # elsewhere as "fused"); all equal up to rounding
    rollout: str = "xla"
    fused_dtype: str = "float32"  # matrix products of the fused rollout: float32 or bfloat16
    fused_block: int = 16  # samples per kernel program (a power of 2 >= 16; 16 measured fastest on an H100)

    def check(self) -> None:
        for name in ("iterations", "population", "elites", "horizon", "init_std", "min_std", "unroll",
                     "fused_block"):
            _positive(f"cem.{name}", getattr(self, name))
        if self.rollout not in CEM_ROLLOUTS:
            raise ConfigError(f"cem.rollout must be one of {', '.join(CEM_ROLLOUTS)}, got {self.rollout!r}")
        if self.fused_dtype not in ("float32", "bfloat16"):
            raise ConfigError(f"cem.fused_dtype must be float32 or bfloat16, got {self.fused_dtype!r}")
        if self.fused_block < 16 or self.fused_block & (self.fused_block - 1):
            raise ConfigError(f"cem.fused_block must be a power of 2 >= 16, got {self.fused_block}")
        if self.elites > self.population:
            raise ConfigError(f"cem.elites ({self.elites}) exceeds cem.population ({self.population})")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"cem.gamma must lie in [0, 1), got {self.gamma}")


@dataclass(frozen=True)
class MPCConfig:
    """Receding-horizon control with planning latency (paper Sec. 3.3)."""

    mode: str = "async"  # ideal | sync | async
    replan_every: int = 12  # control steps (72 ms)
    latency: int = 10  # control steps the planner takes (under 60 ms)

    def check(self) -> None:
        if self.mode not in MPC_MODES:
            raise ConfigError(f"mpc.mode: unknown {self.mode!r}; known: {', '.join(MPC_MODES)}")
        _positive("mpc.replan_every", self.replan_every)
        if not 0 <= self.latency <= self.replan_every:
            raise ConfigError(f"mpc.latency ({self.latency}) must lie in [0, mpc.replan_every = "
                              f"{self.replan_every}]")


@dataclass(frozen=True)
class LoopConfig:
    """The collect/train alternation (paper Sec. 2 and 5.2)."""

    total_episodes: int = 36  # exploration episodes included (45,000 control steps)
    episodes_per_round: int = 3  # MPC episodes collected with one model (retrain every 3)

    def check(self) -> None:
        _positive("loop.total_episodes", self.total_episodes)
        _positive("loop.episodes_per_round", self.episodes_per_round)


@dataclass(frozen=True)
class BufferConfig:
    """On-device replay buffer: whole episodes, fixed capacity."""

    capacity: int = 36  # episodes; the paper protocol collects 36 (45,000 transitions)

    def check(self) -> None:
        _positive("buffer.capacity", self.capacity)


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    tg: TGConfig = field(default_factory=TGConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    buffer: BufferConfig = field(default_factory=BufferConfig)
    explore: ExploreConfig = field(default_factory=ExploreConfig)
    cem: CEMConfig = field(default_factory=CEMConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    @property
    def state_frames(self) -> int:
        """Observations the robot's state keeps: the model's history, or more when the task's
        yaw-rate window reaches further back."""
        return max(self.robot.history, self.task.yaw_rate_window + 1)

    @property
    def episode_steps(self) -> int:
        return int(round(self.task.episode_time / self.robot.control_dt))

    # the presets (Config.paper(), Config.smoke(), ...: set below from core/presets.py, each one's
    # changes to these defaults, the paper's numbers)
    @classmethod
    def from_changes(cls, changes: dict) -> "Config":
        """The defaults with `changes` (section -> field -> value) made."""
        base = cls()
        return base.replace(**{s: dataclasses.replace(getattr(base, s), **f) for s, f in changes.items()})

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    def validate(self) -> "Config":
        """Every number finite, each section's own ranges, then what ties sections together."""
        _finite(self)
        for sec in dataclasses.fields(self):
            getattr(self, sec.name).check()
        _check_across(self)
        return self

    # serialising and --set overrides: mjx_mbrl/overrides.py
    def override(self, assignments: list[str]) -> "Config":
        """Apply "section.field=value" strings (e.g. "cem.horizon=50", "model.hidden=128,128")."""
        return overrides.apply(self, assignments)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def portable_dict(self) -> dict:
        """to_dict without machine-specific paths: for comparing configs across machines."""
        return overrides.portable(self)

    def differences(self, other: "Config") -> list[str]:
        """'section.field' of every (portable) field where the two configs differ."""
        return overrides.differences(self, other)

    @classmethod
    def from_dict(cls, d: dict) -> "Config":
        """Inverse of to_dict (JSON round trip: lists become tuples again). The sections a config
        no longer carries (RETIRED, in older checkpoints) are left out."""
        return overrides.from_dict(cls, {k: v for k, v in d.items() if k not in RETIRED})


# sections older checkpoints' configs carry and this one does not: the Brax learners' (baselines/config.py)
RETIRED = ("ppo", "sac")
ACTIVATIONS = ("tanh", "relu", "swish")
TRAIN_DTYPES = ("float32", "bfloat16")
LOSS_ROLLOUTS = ("step", "carried", "fused")
FINETUNE = ("all", "last")
MPC_MODES = ("ideal", "sync", "async")
CEM_ROLLOUTS = ("xla", "fused", "fused_sample", "fused_plan")


# the longest reach of a leg, hip to toe (m): its upper link and the long lower link (sim/legs.py)
LEG_REACH = 0.112 + 0.2315


def top_speed(r: RobotConfig) -> float:
    """An upper bound on the forward speed (m/s) the legs can carry the body at: a toe in stance
    moves the body at most its sweep, 2 sin(robot.swing_limit) x the leg's reach per TG cycle, at
    most robot.max_phase_rate / 2 pi cycles a second."""
    return 2.0 * math.sin(min(r.swing_limit, math.pi / 2)) * LEG_REACH * r.max_phase_rate / (2.0 * math.pi)


def _check_bounds(cfg: Config) -> None:
    """Upper bounds where a larger value cannot make sense; each message says where it comes from."""
    t, steps = cfg.task, cfg.episode_steps
    for name, v in (("sim.obs_delay", cfg.sim.obs_delay), ("model.obs_delay", cfg.model.obs_delay)):
        if v >= steps:
            raise ConfigError(f"{name} ({v} steps) must be below an episode's {steps} steps (task.episode_time / "
                              f"robot.control_dt): no observation would arrive within the episode")
    if cfg.cem.horizon > steps:
        raise ConfigError(f"cem.horizon ({cfg.cem.horizon} steps) is longer than an episode ({steps} steps, "
                          f"task.episode_time / robot.control_dt)")
    v_max = top_speed(cfg.robot)
    for name, std, bound, why in (("sim.noise_vel", cfg.sim.noise_vel, 5 * v_max,
                                   "m/s: 5x the fastest the legs can carry the body"),
                                  ("sim.noise_rpy", cfg.sim.noise_rpy, math.pi, "rad: half a turn"),
                                  ("sim.noise_motor", cfg.sim.noise_motor, math.pi, "rad: half a turn of a motor")):
        if std > bound:
            raise ConfigError(f"{name} ({std}) must be at most {bound:.3g} {why}")
    speeds = [("task.top_speed", t.top_speed), ("task.backward_speed", t.backward_speed)]
    if t.name.startswith("speed:"):
        speeds.append(("task.name", float(t.name.split(":", 1)[1])))
    for name, v in speeds:
        if abs(v) > v_max:
            raise ConfigError(f"{name}: {v} m/s is faster than the legs can carry the body ({v_max:.2f} m/s: "
                              f"a toe sweeps at most 2 sin(robot.swing_limit) x {LEG_REACH:.3f} m per TG cycle, "
                              f"at most robot.max_phase_rate / 2 pi cycles a second)")


def _check_across(cfg: Config) -> None:
    """The ranges that tie one section to another."""
    _check_bounds(cfg)
    r, c, mpc, lp, ex = cfg.robot, cfg.cem, cfg.mpc, cfg.loop, cfg.explore
    if not 0.0 <= cfg.tg.nominal_rate <= r.max_phase_rate:
        raise ConfigError(f"tg.frequency ({cfg.tg.frequency} Hz) must lie in [0, robot.max_phase_rate / 2 pi]")
    if cfg.task.episode_time < r.control_dt:
        raise ConfigError("task.episode_time is shorter than one robot.control_dt")
    if cfg.model.multi_step > cfg.episode_steps:
        raise ConfigError(f"model.multi_step ({cfg.model.multi_step}) is longer than an episode "
                          f"({cfg.episode_steps} steps)")
    if mpc.replan_every > c.horizon:
        raise ConfigError(f"mpc.replan_every ({mpc.replan_every}) is longer than cem.horizon ({c.horizon})")
    if mpc.latency + mpc.replan_every > c.horizon:
        raise ConfigError(f"mpc.latency + mpc.replan_every ({mpc.latency + mpc.replan_every}) exceeds "
                          f"cem.horizon ({c.horizon}): a plan would run out before the next one lands")
    if ex.episodes > lp.total_episodes or (lp.total_episodes - ex.episodes) % lp.episodes_per_round:
        raise ConfigError(
            f"loop.total_episodes ({lp.total_episodes}) minus explore.episodes ({ex.episodes}) must be "
            f"a non-negative multiple of loop.episodes_per_round ({lp.episodes_per_round})")
    if c.rollout != "xla" and len(cfg.model.hidden) != 1:
        raise ConfigError(f"cem.rollout={c.rollout} runs models of one hidden layer; model.hidden is {cfg.model.hidden}")
    if c.rollout == "fused_plan":
        tasks.check_tracking(cfg.task.name, "cem.rollout=fused_plan")
    if cfg.buffer.capacity < lp.total_episodes:
        raise ConfigError(f"buffer.capacity ({cfg.buffer.capacity}) must hold loop.total_episodes "
                          f"({lp.total_episodes})")


def _finite(cfg: "Config") -> None:
    """Every number in every section is finite (NaN and inf pass comparisons like `x < 0` unseen)."""
    for sec in dataclasses.fields(cfg):
        sub = getattr(cfg, sec.name)
        for f in dataclasses.fields(sub):
            value = getattr(sub, f.name)
            for v in value if isinstance(value, tuple) else (value,):
                if isinstance(v, float) and not math.isfinite(v):
                    raise ConfigError(f"{sec.name}.{f.name} must be a finite number, got {value}")


def _positive(name: str, value) -> None:
    if not value > 0:
        raise ConfigError(f"{name} must be positive, got {value}")


for _name, _changes in presets.CHANGES.items():  # Config.paper(), Config.laptop(), ..., Config.smoke()
    setattr(Config, _name, classmethod(lambda cls, changes=_changes: cls.from_changes(changes)))
PRESETS = {name: getattr(Config, name) for name in presets.CHANGES}


def preset(name: str) -> Config:
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]().validate()
