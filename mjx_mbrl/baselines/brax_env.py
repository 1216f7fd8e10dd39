"""The Minitaur as a standard Brax environment (`brax.envs.Env`), for model-free learners.

Built on the project's own `Robot` and task registry: the same physics, the same TG action space
and bounds, the same rewards and 1250-step episodes. What the Brax convention adds:
- actions in [-1, 1]^A (what Brax's tanh policies emit), mapped affinely onto the robot's action
  bounds. With the TG (`tg.enabled`, default) A = 12: [swing residual x4, extension residual x4,
  phase rate x4]. Without it (`--set tg.enabled=false`, the raw-motor variant) A = 8: the leg pose
  commanded directly (swing, extension: a linear map of the 8 motor angles), phase rates fixed;
- observation (73,): the last `robot.history` (4) 18-D observations, oldest first, flattened (the
  dynamics model's input), then the time since the episode began (s), which the task's speed
  profile depends on (the planner knows it through its reward);
- reward per step r dt, so that an episode's summed reward is the project's return (sum of r dt);
  a fall ends the episode and adds `tasks.fall_penalty`: the return of standing still for the rest
  of the episode. Without it every reward is negative and falling early would pay.
Per-step metrics (summed over an episode by Brax's evaluator): `task_return` (r dt, no penalty),
`speed_const` and `const_steps` (forward speed and count of the steps after the ramp), `fell`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_mbrl.core import tasks
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.core import obs as O
from mjx_mbrl.sim.robot import Robot  # before brax: robot.py imports mjx quietly

from brax.envs.base import Env, State  # noqa: E402


class MinitaurEnv(Env):
    def __init__(self, cfg: Config, robot: Robot | None = None):
        if cfg.sim.impl == "warp":  # Brax batches the env itself: MuJoCo Warp's contact buffer would not know its size
            raise ConfigError("the Brax baselines run on sim.impl=jax (or auto, which takes it for them)")
        self.cfg = cfg
        self.robot = robot or Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames)
        self.use_tg = bool(cfg.tg.enabled)
        self.dt = cfg.robot.control_dt
        self.episode_steps = cfg.episode_steps
        self._low, self._high = self.robot.bounds(self.use_tg)
        self._penalty = tasks.fall_penalty(cfg.task, self.dt, self.episode_steps)

    @property
    def observation_size(self) -> int:
        return self.cfg.robot.history * O.DIM + 1

    @property
    def action_size(self) -> int:
        return 12 if self.use_tg else 8

    @property
    def backend(self) -> str:
        return "mjx"

    def robot_action(self, u):
        """[-1, 1]^A (..., A) -> the robot's 12-D action inside its bounds."""
        if not self.use_tg:  # the phase rates are fixed (low == high)
            u = jnp.concatenate([u, jnp.zeros(u.shape[:-1] + (4,), u.dtype)], -1)
        return self._low + 0.5 * (jnp.clip(u, -1.0, 1.0) + 1.0) * (self._high - self._low)

    def observation(self, rs):
        recent = rs.history[-self.cfg.robot.history:]
        return jnp.concatenate([recent.reshape(-1), (rs.t * self.dt)[None].astype(jnp.float32)])

    def _metrics(self, rs, task_return, fell):
        const = (rs.t * self.dt >= self.cfg.task.ramp_time).astype(jnp.float32)
        return {"task_return": task_return, "speed_const": rs.obs[0] * const, "const_steps": const,
                "fell": fell.astype(jnp.float32)}

    def reset(self, rng: jax.Array) -> State:
        rs = self.robot.reset(rng, self.use_tg)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=rs, obs=self.observation(rs), reward=zero, done=zero,
                     metrics=self._metrics(rs, zero, zero > 0), info={})

    def step(self, state: State, u: jax.Array) -> State:
        rs0 = state.pipeline_state
        action = self.robot_action(u)
        rs = self.robot.step(rs0, action)
        r, _ = tasks.reward(rs.history, action, rs.t * self.dt, self.cfg.task, self.dt)
        task_return = r * self.dt
        fell = rs.done & ~rs0.done
        reward = task_return + jnp.where(fell, self._penalty[jnp.minimum(rs.t, self.episode_steps)], 0.0)
        # keep what wrappers put into metrics (Brax's evaluator adds "reward")
        metrics = {**state.metrics, **self._metrics(rs, task_return, fell)}
        return state.replace(pipeline_state=rs, obs=self.observation(rs), reward=reward,
                             done=rs.done.astype(jnp.float32), metrics=metrics)
