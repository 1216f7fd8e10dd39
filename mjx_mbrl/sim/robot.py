"""The simulated Minitaur in MJX: pure, jittable, vmappable `reset(key)` and `step(state, action)`.

One `step` is one 6 ms control step: the TG turns the 12-D action into leg commands, the leg model
turns those into 8 desired motor angles, and the MJCF's PD actuators track them over the physics
substeps. The robot knows nothing of rewards (tasks.py) or planners.

Observation (18,): [base linear velocity in the heading frame (3), roll, pitch, yaw (3),
8 motor angles, 4 TG phases]. The heading frame is the world frame turned by the base's yaw, so
the first component is the forward speed whatever the heading.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import io
import math

import jax
import jax.numpy as jnp
import mujoco
from flax import struct

from mjx_mbrl.sim import legs, realism, tg
from mjx_mbrl.core.obs import PHASES, RPY, TWO_PI
from mjx_mbrl.core.config import RobotConfig, SimConfig, TGConfig

with contextlib.redirect_stdout(io.StringIO()):  # mjx prints a notice when the optional warp is absent
    from mujoco import mjx



@struct.dataclass
class RobotState:
    data: mjx.Data
    phase: jax.Array  # (4,) TG phases
    obs: jax.Array  # (18,)
    history: jax.Array  # (history, 18), oldest first; history[-1] == obs
    t: jax.Array  # () int32 control steps taken
    fallen: jax.Array  # () bool
    nan: jax.Array  # () bool: the physics or the action produced a non-finite value
    done: jax.Array  # () bool: fallen or nan; a done state no longer changes
    use_tg: jax.Array  # () bool: the TG shapes the leg commands (False: the "without TG" ablation)
    true_obs: jax.Array  # (18,) the true state's observation (== obs on the ideal robot)
    rough: realism.State | None  # the rough robot's own state (None on the ideal robot)


def quat_to_rpy(q):
    """MuJoCo quaternion (..., 4) as (w, x, y, z) -> roll, pitch, yaw (..., 3), ZYX convention."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw], -1)


def physics_impl(sim_cfg: SimConfig, worlds: int | None) -> str:
    """The physics a Robot runs: sim.impl, or for "auto" MuJoCo Warp where it is measured faster
    and learns the same (on a GPU: docs/BENCHMARKS.md) and can run: warp-lang installed, the
    ideal robot, and a caller that sizes Warp's shared contact buffer for its batch (`worlds`
    given); else MJX's JAX path."""
    if sim_cfg.impl != "auto":
        return sim_cfg.impl
    warp = (worlds is not None and not sim_cfg.enabled and jax.default_backend() == "gpu"
            and importlib.util.find_spec("warp") is not None)
    return "warp" if warp else "jax"


def _put_model(mj_model, impl: str):
    """The MJX model of `mj_model` on the first local device, for MJX's JAX path or MuJoCo Warp."""
    if impl == "jax":
        return mjx.put_model(mj_model, device=jax.local_devices()[0])
    import warp  # optional: MuJoCo Warp is bundled with mujoco-mjx, its warp-lang runtime is not
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType

    warp.config.log_level = warp.LOG_WARNING  # else every kernel module's load goes to stdout (JSON rows)
    with contextlib.redirect_stdout(io.StringIO()):
        model = mjx.put_model(mj_model, impl="warp")
    # The MJCF caps the solver at 4 iterations on purpose (MJX speed): Warp would print a warning
    # whenever that cap is reached. Its buffer overflows (contacts, constraints) still warn.
    o = model.opt._impl
    quiet = int(o.warn_overflow) & ~int(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS)
    return model.replace(opt=model.opt.replace(_impl=o.replace(warn_overflow=quiet)))


@functools.lru_cache(maxsize=8)
def _simulator(xml_path: str, control_dt: float, impl: str = "jax"):
    """(MjModel, mjx.Model, physics substeps per control step, jitted control-step physics, jitted
    forward kinematics) of one MJCF file, shared by all Robots of it. The physics are inner jits, so
    every graph that contains them reuses one trace (and vmap one batched trace) instead of tracing
    MJX again: tracing, not XLA, was half of a CPU smoke run's compile time."""
    mj_model = mujoco.MjModel.from_xml_path(xml_path)
    model = _put_model(mj_model, impl)
    substeps = round(control_dt / mj_model.opt.timestep)
    if not math.isclose(substeps * mj_model.opt.timestep, control_dt, rel_tol=1e-6):
        raise ValueError(f"robot.control_dt ({control_dt}) is not a multiple of the MJCF timestep "
                         f"({mj_model.opt.timestep})")
    physics = jax.jit(lambda d: jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(model, x), d))
    return mj_model, model, substeps, physics, jax.jit(lambda d: mjx.forward(model, d))


def _make_data(mj_model, model, impl: str, worlds: int):
    """Initial mjx.Data. MuJoCo Warp keeps one contact buffer for all the worlds of a batch (its
    contact fields are not batched): it holds `worlds` robots' contacts, at most one for each of the
    MJCF's contact pairs (toe spheres on the floor plane), so it cannot overflow (an overflow would
    drop contacts silently) as long as no more than `worlds` robots step in one batch."""
    if impl == "jax":
        return mjx.make_data(model, device=jax.local_devices()[0])
    with contextlib.redirect_stdout(io.StringIO()):
        return mjx.make_data(mj_model, impl="warp", naconmax=max(1, mj_model.npair) * worlds)


def _where(cond, a: RobotState, b: RobotState) -> RobotState:
    """a where cond, else b, leaf by leaf; mjx.Data through Data.where, which leaves MuJoCo Warp's
    unbatched buffers (contacts, constraints: the step's scratch space) alone."""
    rest = jax.tree.map(lambda x, y: jnp.where(cond, x, y), a.replace(data=None), b.replace(data=None))
    return rest.replace(data=b.data.where(cond, a.data))


@functools.lru_cache(maxsize=8)
def _torque_model(xml_path: str):
    """The MJCF with its position actuators turned into plain torque inputs (ctrl = N m): the rough
    robot computes PD, strength and motor limits itself at every physics step (realism.py)."""
    mj = mujoco.MjModel.from_xml_path(xml_path)
    kp, kv = mj.actuator_gainprm[:, 0].copy(), -mj.actuator_biasprm[:, 2].copy()
    saturation = float(mj.actuator_forcerange[0, 1])
    mj.actuator_gainprm[:, 0] = 1.0
    mj.actuator_biasprm[:] = 0.0
    mj.actuator_ctrllimited[:] = 0
    mj.actuator_forcelimited[:] = 0
    return mjx.put_model(mj, device=jax.local_devices()[0]), jnp.asarray(kp), jnp.asarray(kv), saturation


@functools.partial(jax.jit, static_argnames=("substeps",))
def _rough_physics(model, data, target, motors: realism.Motors, substeps: int):
    """One control step of the rough robot: at every physics step the PD torque towards `target`
    (8,), scaled and limited (realism.motor_torque), drives the torque-input model. ctrl is left
    holding the targets, as on the ideal robot."""
    def sub(_, d):
        tau = realism.motor_torque(target, d.qpos[motors.qpos], d.qvel[motors.qvel], motors)
        return mjx.step(model, d.replace(ctrl=tau))
    return jax.lax.fori_loop(0, substeps, sub, data).replace(ctrl=target)


class Robot:
    """Holds the (static) model; its methods are pure functions of their arguments."""

    def __init__(self, robot_cfg: RobotConfig, tg_cfg: TGConfig, sim_cfg: SimConfig = SimConfig(),
                 frames: int | None = None, worlds: int | None = None):
        """frames: observations the state's history keeps (default robot_cfg.history; Config.state_frames
        when a task looks further back); worlds: the most robots one vmapped batch steps (sizes
        MuJoCo Warp's shared contact buffer; None: unsized, so sim.impl=auto takes the JAX path and
        sim.impl=warp steps one robot at a time). The physics run is `self.impl`."""
        self.robot_cfg, self.tg_cfg, self.sim_cfg = robot_cfg, tg_cfg, sim_cfg
        self.frames = robot_cfg.history if frames is None else frames
        self.impl = physics_impl(sim_cfg, worlds)
        self.mj_model, self.mjx_model, self.substeps, self._physics, self._forward = _simulator(
            robot_cfg.xml_path, robot_cfg.control_dt, self.impl)
        m = self.mj_model
        adr = lambda name: int(m.jnt_qposadr[m.joint(name).id])
        self.motor_qpos = jnp.array([adr(f"motor_{ab}_{n}") for n in legs.LEGS for ab in "ab"])
        self.knee_qpos = jnp.array([adr(f"knee_{ab}_{n}") for n in legs.LEGS for ab in "ab"])
        self.motor_qvel = jnp.array(
            [int(m.jnt_dofadr[m.joint(f"motor_{ab}_{n}").id]) for n in legs.LEGS for ab in "ab"])
        self.toe_site = [m.site(f"toe_{n}").id for n in legs.LEGS]
        self.toe_radius = float(m.geom("toe_fl").size[0])
        self.action_low, self.action_high = tg.action_bounds(robot_cfg)
        self._data0 = _make_data(m, self.mjx_model, self.impl, worlds or 1)
        if sim_cfg.enabled:
            self.base_body = m.body("base").id
            tm, kp, kv, saturation = _torque_model(robot_cfg.xml_path)
            self.motors = realism.Motors(kp, kv, self.motor_qpos, self.motor_qvel, saturation=saturation, sim=sim_cfg)
            self._torque_model = tm
            self._nominal = (tm.pair_friction, tm.body_mass, tm.body_inertia)

    # -- pure functions ------------------------------------------------------------------------

    def pose_qpos(self, motors, base_xy_yaw=(0.0, 0.0, 0.0)):
        """Joint positions (nq,) for motor angles (8,), knees closing the loops, toes on the floor."""
        m = self.mj_model
        qa, qb = legs.knee_angles(motors[0::2], motors[1::2])
        _, _, _, toe = legs.five_bar(motors[0::2], motors[1::2])
        height = jnp.max(-toe[:, 1]) + self.toe_radius  # hips are level with the base origin
        x, y, yaw = base_xy_yaw
        qpos = jnp.asarray(m.qpos0, jnp.float32)
        qpos = qpos.at[0:3].set(jnp.stack([jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32), height]))
        qpos = qpos.at[3:7].set(jnp.stack([jnp.cos(yaw / 2), 0.0 * yaw, 0.0 * yaw, jnp.sin(yaw / 2)]))
        qpos = qpos.at[self.motor_qpos].set(motors)
        return qpos.at[self.knee_qpos].set(jnp.stack([qa, qb], -1).reshape(8))

    def reset(self, key, use_tg, sim_knobs: realism.Knobs | None = None) -> RobotState:
        """A standing robot at the TG's initial phases, with small random perturbations. use_tg
        (a knob, may be traced) selects the action space for the whole episode; `sim_knobs` the
        rough robot's noise, delay and physics ranges (default: the robot's SimConfig; unused on
        the ideal robot)."""
        c = self.robot_cfg
        use_tg = jnp.asarray(use_tg, bool)
        k_yaw, k_mot, k_ph, k_drop = jax.random.split(key, 4)
        u = lambda k, n, w: jax.random.uniform(k, n, minval=-w, maxval=w)
        phase = jnp.mod(tg.initial_phase(self.tg_cfg) + u(k_ph, (4,), c.init_phase), TWO_PI)
        swing, ext = tg.leg_command(phase, jnp.zeros(12), c, self.tg_cfg, use_tg)
        motors = legs.leg_to_motor(swing, ext) + u(k_mot, (8,), c.init_motor)
        qpos = self.pose_qpos(motors, (0.0, 0.0, u(k_yaw, (), c.init_yaw)))
        drop = jax.random.uniform(k_drop, (), maxval=c.init_drop)
        data = self._data0.replace(qpos=qpos.at[2].add(drop), ctrl=motors)
        data = self._forward(data)
        true = self.observe(data, phase)
        obs, rough = true, None
        if self.sim_cfg.enabled:
            sk = realism.knobs(self.sim_cfg) if sim_knobs is None else sim_knobs
            rough, obs = realism.observe(realism.init(jax.random.fold_in(key, 1), sk, self.sim_cfg, true), true, 0)
            obs = obs.at[PHASES].set(phase)
        false = jnp.zeros((), bool)
        state = RobotState(
            data=data, phase=phase, obs=obs, history=jnp.tile(obs, (self.frames, 1)),
            t=jnp.zeros((), jnp.int32), fallen=false, nan=false, done=false, use_tg=use_tg, true_obs=true, rough=rough)
        # Every leaf made to depend on the key (values unchanged): under vmap the whole state is then
        # batched from the start, and lax.scan's batching rule batches an episode's body once instead
        # of again for each carry that turns batched (halves tracing a vmapped episode of MJX).
        return _where(drop >= 0, state, state)

    def bounds(self, use_tg):
        """Action bounds (low (12,), high (12,)) with or without the TG."""
        return tg.bounds(self.robot_cfg, self.tg_cfg, use_tg)

    def clip_action(self, action, use_tg):
        return jnp.clip(action, *self.bounds(use_tg))

    def motor_targets(self, phase, action, use_tg):
        """Desired motor angles (8,) for the TG phases (4,) and a clipped action (12,)."""
        swing, ext = tg.leg_command(phase, action, self.robot_cfg, self.tg_cfg, use_tg)
        return legs.leg_to_motor(swing, ext)

    def step(self, state: RobotState, action) -> RobotState:
        """Advance one control step. Done states are returned unchanged."""
        bad_action = ~jnp.all(jnp.isfinite(action))
        action = self.clip_action(jnp.nan_to_num(action), state.use_tg)
        ctrl = self.motor_targets(state.phase, action, state.use_tg)
        if self.sim_cfg.enabled:
            ph = state.rough.physics
            model = realism.model_for(self._torque_model, ph, self.base_body, self._nominal)
            motors = self.motors.replace(strength=ph.motor_strength, motor_model=state.rough.knobs.motor_model)
            data = _rough_physics(model, state.data, ctrl, motors, self.substeps)
        else:
            data = self._physics(state.data.replace(ctrl=ctrl))
        phase = tg.advance(state.phase, action[8:12], self.robot_cfg.control_dt)
        nan = bad_action | ~(jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel)))
        # Keep the last finite physics state so that nothing downstream sees NaN; the flag says why.
        data = data.where(nan, state.data)
        true = self.observe(data, phase)
        obs, rough = true, None
        if self.sim_cfg.enabled:
            rough, obs = realism.observe(state.rough, true, state.t + 1)
            obs = obs.at[PHASES].set(phase)  # the TG phases are the controller's own, never stale
        rpy = true[RPY]
        fallen = (jnp.max(jnp.abs(rpy[:2])) > self.robot_cfg.fall_angle) | (data.qpos[2] < self.robot_cfg.fall_height)
        new = RobotState(
            data=data, phase=phase, obs=obs,
            history=jnp.concatenate([state.history[1:], obs[None]], 0),
            t=state.t + 1, fallen=fallen, nan=nan, done=fallen | nan, use_tg=state.use_tg, true_obs=true,
            rough=rough)
        return _where(state.done, state, new)

    def observe(self, data: mjx.Data, phase) -> jax.Array:
        rpy = quat_to_rpy(data.qpos[3:7])
        c, s = jnp.cos(rpy[2]), jnp.sin(rpy[2])
        v = data.qvel[0:3]  # free joint: world-frame linear velocity
        v_heading = jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])
        return jnp.concatenate([v_heading, rpy, data.qpos[self.motor_qpos], phase])  # layout: obs.py

    # -- helpers for analysis (host or traced) ------------------------------------------------------

    def toe_positions(self, data: mjx.Data):
        """(4, 3) world toe positions."""
        return data.site_xpos[jnp.array(self.toe_site)]

    def loop_residual(self, data: mjx.Data):
        """Largest ankle gap (m) of the four five-bar loops."""
        m = self.mj_model
        gaps = []
        for n in legs.LEGS:
            a = m.body(f"lower_a_{n}").id
            b = m.body(f"lower_b_{n}").id
            eq = m.equality(f"loop_{n}").id
            pa = data.xpos[a] + data.xmat[a] @ jnp.asarray(m.eq_data[eq, 0:3])
            pb = data.xpos[b] + data.xmat[b] @ jnp.asarray(m.eq_data[eq, 3:6])
            gaps.append(jnp.linalg.norm(pa - pb))
        return jnp.max(jnp.stack(gaps))

