"""Host-side environments in gymnasium's conventions: one robot, stepped from Python,
for the real-time controller (realtime.py) and for anything else that drives a robot step by step.

`MjxMinitaur`: the project's MJX robot (jitted reset and step). Observation (18,) as in obs.py (as
the robot observes it: with cfg.sim's noise and delay), action (12,) the TG action; reward the
configured task's on the observed history; terminated on a fall, truncated at the episode's end.
`PyBulletMinitaur`: PyBullet's Minitaur behind the same observation and action (optional extra).
"""

from __future__ import annotations

import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.learn import loop
from mjx_mbrl.core import obs as O, tasks
from mjx_mbrl.sim import tg
from mjx_mbrl.core.config import Config
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.sim import legs
from mjx_mbrl.sim.robot import quat_to_rpy


class MjxMinitaur(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, cfg: Config, use_tg: bool | None = None):
        use_tg = cfg.tg.enabled if use_tg is None else use_tg  # by default as the config says
        self.cfg, self.dt = cfg, cfg.robot.control_dt
        self.robot = Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames)
        knobs = loop.knobs(cfg)
        low, high = (np.asarray(b, np.float32) for b in tg.bounds(cfg.robot, cfg.tg, jnp.asarray(use_tg)))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (O.DIM,), np.float32)
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._reset = jax.jit(lambda k: self.robot.reset(k, use_tg, knobs.sim))

        def step(s, a):
            s = self.robot.step(s, a)
            return s, tasks.reward(s.history, a, s.t * self.dt, cfg.task, self.dt)[0]
        self._step = jax.jit(step)
        self.state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """options={"key": a JAX key} fixes the reset draw exactly (as loop.mpc_episode draws it)."""
        super().reset(seed=seed)
        key = (options or {}).get("key")
        if key is None:
            key = jax.random.PRNGKey(0 if seed is None else seed)
        self.state = self._reset(key)
        return np.asarray(self.state.obs), {"true_obs": np.asarray(self.state.true_obs)}

    def step(self, action):
        self.state, reward = self._step(self.state, jnp.asarray(action, jnp.float32))
        s = self.state
        return (np.asarray(s.obs), float(reward), bool(s.done), int(s.t) >= self.cfg.episode_steps,
                {"true_obs": np.asarray(s.true_obs)})


# -- PyBullet's Minitaur (the paper's simulator) ------------------------------------------------------

PYBULLET_EXTRA = "pip install 'mjx_mbrl[pybullet]' (pybullet 3.2.7 has wheels for Python 3.10 and 3.11 only)"


def _pybullet_minitaur_module():
    """PyBullet's own `pybullet_envs/bullet/minitaur.py` (the Minitaur class and its motor model),
    loaded from the installed package without running `pybullet_envs/__init__.py`, which imports
    the old `gym`."""
    import importlib.util
    import os
    import sys
    import types

    try:
        spec = importlib.util.find_spec("pybullet_envs")
    except ImportError:
        spec = None
    if spec is None or importlib.util.find_spec("pybullet") is None:
        raise ImportError(f"PyBullet is not installed: {PYBULLET_EXTRA}")
    if "_mjx_mbrl_pybullet.minitaur" in sys.modules:
        return sys.modules["_mjx_mbrl_pybullet.minitaur"]
    folder = os.path.join(os.path.dirname(spec.origin), "bullet")
    pkg = types.ModuleType("_mjx_mbrl_pybullet")
    pkg.__path__ = [folder]  # so that its `from . import motor` finds motor.py beside it
    sys.modules["_mjx_mbrl_pybullet"] = pkg
    mspec = importlib.util.spec_from_file_location("_mjx_mbrl_pybullet.minitaur", os.path.join(folder, "minitaur.py"))
    mod = importlib.util.module_from_spec(mspec)
    sys.modules[mspec.name] = mod
    mspec.loader.exec_module(mod)
    return mod


def to_pybullet_leg_model(swing, extension):
    """The project's leg command (swing, extension) (..., 4) -> PyBullet's `ConvertFromLegModel`
    input (..., 8): [swing x 4, 1 - extension x 4]. PyBullet measures its motor angles from the
    upward vertical (ours from the downward one), so its "+1.5" term takes 1 - e; its swing term
    turns the toe forward for positive swing, as ours does (tests/test_pybullet.py)."""
    return np.concatenate([np.asarray(swing), 1.0 - np.asarray(extension)], -1)


def from_pybullet_motors(angles):
    """PyBullet's 8 motor angles (GetMotorAngles: direction-adjusted, legs fl, bl, fr, br, L then R)
    -> (swing (4,), extension (4,)) of the project's leg model, inverting ConvertFromLegModel
    (numpy or jax arrays)."""
    a = angles.reshape(4, 2)
    common = 0.5 * (a[:, 0] + a[:, 1])  # pi - (pi/4) (B + 1.5)
    diff = 0.5 * (a[:, 0] - a[:, 1]) * np.array([1.0, 1.0, -1.0, -1.0])  # (pi/4) swing
    b = (math.pi - common) / (math.pi / 4) - 1.5
    return diff / (math.pi / 4), 1.0 - b


def _observation(quat_xyzw, velocity, angles, phase):
    """The 18-D observation from PyBullet's base state and motor angles (jitted once per env)."""
    x, y, z, w = quat_xyzw
    rpy = quat_to_rpy(jnp.stack([w, x, y, z]))
    c, s = jnp.cos(rpy[2]), jnp.sin(rpy[2])
    v = velocity
    v_heading = jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])
    return jnp.concatenate([v_heading, rpy, legs.leg_to_motor(*from_pybullet_motors(angles)), phase])


class PyBulletMinitaur(gym.Env):
    """PyBullet's Minitaur (its URDF, Minitaur class and, by default, its accurate DC motor model)
    behind the same 18-D observation and 12-D TG action as the MJX robot: the project's TG turns
    the action into leg commands, mapped onto PyBullet's leg model; 1 ms physics steps, 6 per
    6 ms control step (as the paper group's PyBullet Minitaur envs), 60 solver iterations (their
    gym env's default is 300; not compared)."""

    metadata = {"render_modes": []}

    def __init__(self, cfg: Config, use_tg: bool | None = None, accurate_motor_model: bool = True,
                 time_step: float = 0.001):
        use_tg = cfg.tg.enabled if use_tg is None else use_tg  # by default as the config says
        import pybullet
        import pybullet_data
        from pybullet_utils import bullet_client

        mod = _pybullet_minitaur_module()
        self.cfg, self.dt, self.use_tg = cfg, cfg.robot.control_dt, use_tg
        self.repeat = round(self.dt / time_step)
        if self.repeat < 1 or not math.isclose(self.repeat * time_step, self.dt, rel_tol=1e-6):
            raise ValueError(f"robot.control_dt ({self.dt}) is not a whole number of PyBullet steps of {time_step} s")
        self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        kw = ({"accurate_motor_model_enabled": True, "motor_kp": 1.0, "motor_kd": 0.015}
              if accurate_motor_model else {"pd_control_enabled": True})

        def build():  # the world from nothing: an episode owes nothing to the ones before it
            c = self.client
            c.resetSimulation()
            c.setAdditionalSearchPath(pybullet_data.getDataPath())
            c.setPhysicsEngineParameter(numSolverIterations=60)
            c.setTimeStep(time_step)
            c.setGravity(0, 0, -9.81)
            c.loadURDF("plane.urdf")
            self.minitaur = mod.Minitaur(c, urdf_root=pybullet_data.getDataPath(), time_step=time_step, **kw)
        self._build = build
        build()
        low, high = (np.asarray(b, np.float32) for b in tg.bounds(cfg.robot, cfg.tg, jnp.asarray(use_tg)))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (O.DIM,), np.float32)
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._low, self._high = low, high
        # one jitted call each per control step: command (and the phases after it), observation, reward
        self._command = jax.jit(lambda ph, a: (tg.leg_command(ph, a, cfg.robot, cfg.tg, use_tg),
                                               tg.advance(ph, a[8:12], self.dt)))
        self._obs = jax.jit(_observation)
        self._reward = jax.jit(lambda h, a, t: tasks.reward(h, a, t, cfg.task, self.dt)[0])

    def _observe(self):
        c, q = self.client, self.minitaur.quadruped
        f32 = lambda x: np.asarray(x, np.float32)
        return np.asarray(self._obs(f32(c.getBasePositionAndOrientation(q)[1]), f32(c.getBaseVelocity(q)[0]),
                                    f32(self.minitaur.GetMotorAngles()), f32(self.phase)))

    def _apply(self, swing, extension, steps):
        cmd = self.minitaur.ConvertFromLegModel(to_pybullet_leg_model(swing, extension))
        for _ in range(steps):
            self.minitaur.ApplyAction(cmd)
            self.client.stepSimulation()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # a fresh world each episode (not Minitaur.Reset(reload_urdf=False), which keeps the solver's
        # and the motor model's state): a resumed run's episodes then equal an uninterrupted run's
        self._build()
        self.phase = np.asarray(tg.initial_phase(self.cfg.tg))
        (swing, ext), _ = self._command(self.phase, np.zeros(12, np.float32))
        self._apply(np.asarray(swing), np.asarray(ext), 300)  # settle onto the floor in the start pose
        self.t = 0
        obs = self._observe()
        self.history = [obs] * self.cfg.state_frames
        return obs, {"true_obs": obs}

    def step(self, action):
        a = np.clip(np.nan_to_num(np.asarray(action, np.float32)), self._low, self._high)
        (swing, ext), phase = self._command(self.phase, a)
        self._apply(np.asarray(swing), np.asarray(ext), self.repeat)
        self.phase = np.asarray(phase)
        self.t += 1
        obs = self._observe()
        self.history = self.history[1:] + [obs]
        reward = float(self._reward(np.stack(self.history), a, np.float32(self.t * self.dt)))
        r = self.cfg.robot
        height = self.client.getBasePositionAndOrientation(self.minitaur.quadruped)[0][2]
        fallen = bool(max(abs(obs[3]), abs(obs[4])) > r.fall_angle or height < r.fall_height)
        return obs, reward, fallen, self.t >= self.cfg.episode_steps, {"true_obs": obs}

    def close(self):
        self.client.disconnect()
