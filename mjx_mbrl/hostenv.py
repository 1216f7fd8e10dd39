"""Host-side environments in gymnasium's conventions (issue 17): one robot, stepped from Python,
for the real-time controller (realtime.py) and for anything else that drives a robot step by step.

`MjxMinitaur`: the project's MJX robot (jitted reset and step). Observation (18,) as in obs.py (as
the robot observes it: with cfg.sim's noise and delay), action (12,) the TG action; reward the
configured task's on the observed history; terminated on a fall, truncated at the episode's end.
"""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl import loop, obs as O, tasks, tg
from mjx_mbrl.config import Config
from mjx_mbrl.robot import Robot


class MjxMinitaur(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, cfg: Config, use_tg: bool = True):
        self.cfg, self.dt = cfg, cfg.robot.control_dt
        self.robot = Robot(cfg.robot, cfg.tg, cfg.sim, cfg.state_frames)
        kn = loop.knobs(cfg)
        low, high = (np.asarray(b, np.float32) for b in tg.bounds(cfg.robot, cfg.tg, jnp.asarray(use_tg)))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (O.DIM,), np.float32)
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._reset = jax.jit(lambda k: self.robot.reset(k, use_tg, kn.sim))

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
