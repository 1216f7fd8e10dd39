"""A simulator as rough as the paper's: sensor noise, observation delay, a DC motor
model and randomized physics, on top of the ideal MJX Minitaur.

Everything here is off in the `paper` preset, and with it off the robot takes exactly today's path
(`SimConfig.enabled` is False: no draws, no extra arrays). With any option on, each episode draws
its physics from `Knobs` (traced, so seeds and sweep settings vmap) and every control step
- delays the observation by `delay` control steps (an exact shift through a buffer of true
  observations; the first steps repeat the reset observation), then
- adds Gaussian noise of `noise` (18,) std per component, in the observation's units (m/s, rad;
  the TG phases are the controller's own state and get none).
The true state still decides falls and is what metrics read (`RobotState.true_obs`).

Motor model (at the physics rate, every 2 ms substep): the PD torque kp (q* - q) - kv q' of the
MJCF's actuators, scaled by the episode's motor strength, clipped to what a DC motor driven from
a supply of V volts can give at its speed w: with winding resistance R and torque constant kt the
current is (v - kt w) / R for a drive voltage |v| <= V, so
    kt (-V - kt w) / R  <=  tau  <=  kt (V - kt w) / R,
and to the MJCF's torque saturation (3.5 N m). Constants from the Minitaur's motor facts
(MINITAUR.md, PyBullet's motor.py: 16 V, 0.186 ohm, 0.0954 N m / A).

Randomized physics per episode (as MuJoCo Playground's locomotion environments randomize):
toe-floor friction, base mass and base inertia as multipliers of the MJCF's values, and each
motor's strength, each uniform in its configured range.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import SimConfig


@struct.dataclass
class Knobs:
    """Traced realism settings (vmappable); ranges are (low, high) multipliers."""

    noise: jax.Array  # (18,) observation noise std per component
    delay: jax.Array  # () int32 control steps, <= SimConfig.obs_delay
    motor_model: jax.Array  # () bool
    friction: jax.Array  # (2,)
    base_mass: jax.Array  # (2,)
    base_inertia: jax.Array  # (2,)
    motor_strength: jax.Array  # (2,)


def knobs(c: SimConfig) -> Knobs:
    noise = jnp.zeros(O.DIM).at[O.VEL].set(c.noise_vel).at[O.RPY].set(c.noise_rpy).at[O.MOTORS].set(c.noise_motor)
    f = lambda r: jnp.asarray(r, jnp.float32)
    return Knobs(noise, jnp.int32(c.obs_delay), jnp.asarray(c.motor_model), f(c.friction), f(c.base_mass),
                 f(c.base_inertia), f(c.motor_strength))


@struct.dataclass
class Physics:
    """One episode's drawn physics."""

    friction: jax.Array  # () multiplier of the toe-floor friction
    base_mass: jax.Array  # ()
    base_inertia: jax.Array  # ()
    motor_strength: jax.Array  # (8,)


@struct.dataclass
class State:
    """What the rough robot carries between control steps."""

    knobs: Knobs
    physics: Physics
    recent: jax.Array  # (obs_delay + 1, 18) true observations, newest last
    key: jax.Array  # this episode's noise stream: step t draws fold_in(key, t)


def draw(key, knobs: Knobs) -> Physics:
    k = jax.random.split(key, 4)
    u = lambda k, r, shape=(): jax.random.uniform(k, shape, minval=r[0], maxval=r[1])
    return Physics(u(k[0], knobs.friction), u(k[1], knobs.base_mass), u(k[2], knobs.base_inertia),
                   u(k[3], knobs.motor_strength, (8,)))


def init(key, knobs: Knobs, c: SimConfig, obs) -> State:
    k_phys, k_noise = jax.random.split(key)
    return State(knobs, draw(k_phys, knobs), jnp.tile(obs, (c.obs_delay + 1, 1)), k_noise)


def observe(s: State, obs, t) -> tuple[State, jax.Array]:
    """Push the true observation `obs` of control step t; return what the controller sees."""
    recent = jnp.concatenate([s.recent[1:], obs[None]], 0)
    seen = recent[recent.shape[0] - 1 - s.knobs.delay]
    noise = s.knobs.noise * jax.random.normal(jax.random.fold_in(s.key, t), obs.shape)
    return s.replace(recent=recent), seen + noise


def torque_limits(speed, c: SimConfig, saturation: float):
    """(low, high) torque (N m) a DC motor can give at `speed` (rad/s) from a c.voltage supply,
    within +-saturation (both: past the no-load speed V / kt the back-EMF brakes, at most as hard
    as the saturation allows)."""
    kt, r, v = c.torque_constant, c.resistance, c.voltage
    return (jnp.clip(kt * (-v - kt * speed) / r, -saturation, saturation),
            jnp.clip(kt * (v - kt * speed) / r, -saturation, saturation))


@struct.dataclass
class Motors:
    """The rough robot's motors in one episode: PD gains kp, kv (8,), where they sit (qpos, qvel:
    the motor joints' addresses), their strength scale and whether the motor model (torque-speed
    limits) is on (traced), and the torque saturation and the motor constants (static)."""

    kp: jax.Array
    kv: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    strength: jax.Array | float = 1.0
    motor_model: jax.Array | bool = True
    saturation: float = struct.field(pytree_node=False, default=0.0)
    sim: SimConfig = struct.field(pytree_node=False, default=SimConfig())


def motor_torque(target, q, qd, motors: Motors):
    """The motors' torque (8,) at one physics step: PD scaled by strength, clipped to the
    saturation, and with the motor model also to the torque-speed limits."""
    saturation = motors.saturation
    tau = motors.strength * (motors.kp * (target - q) - motors.kv * qd)
    low, high = torque_limits(qd, motors.sim, saturation)
    low = jnp.where(motors.motor_model, low, -saturation)
    high = jnp.where(motors.motor_model, high, saturation)
    return jnp.clip(tau, low, high)


def model_for(model, phys: Physics, base_body: int, nominal):
    """The mjx.Model of one episode: friction, base mass and inertia scaled (nominal: the
    unscaled arrays (pair_friction, body_mass, body_inertia))."""
    friction, mass, inertia = nominal
    return model.replace(
        pair_friction=friction.at[:, :2].multiply(phys.friction),
        body_mass=mass.at[base_body].multiply(phys.base_mass),
        body_inertia=inertia.at[base_body].multiply(phys.base_inertia))
