"""The open-loop TG demo: the TG alone (zero residuals, nominal rate) steps in place (Fig. 3b)."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.sim import legs, tg
from mjx_mbrl.learn import loop
from mjx_mbrl.io import plots
from mjx_mbrl.core.config import preset
from mjx_mbrl.core.obs import MOTORS, PHASES, VEL
from mjx_mbrl.sim.robot import Robot


def tg_episode(robot: Robot, key, steps: int) -> loop.Episode:
    """The nominal TG action (zero residuals, nominal rate) from a reset state, one jitted scan."""
    return loop.run_episode(robot, robot.reset(key, robot.tg_cfg.enabled), jnp.tile(tg.nominal_action(robot.tg_cfg), (steps, 1)))


def run_demo(preset_name: str, out: Path, seconds: float, seed: int, video: bool = True) -> dict:
    cfg = preset(preset_name)
    robot = Robot(cfg.robot, cfg.tg, cfg.sim)
    dt = cfg.robot.control_dt
    steps = int(round(seconds / dt))
    out.mkdir(parents=True, exist_ok=True)
    print(f"simulating {steps} control steps of the open-loop TG in MJX (compiling first)...", file=sys.stderr)
    ep = jax.jit(tg_episode, static_argnums=(0, 2))(robot, jax.random.PRNGKey(seed), steps)
    qpos, all_obs = np.asarray(ep.qpos), np.asarray(ep.obs)
    obs = all_obs[1:]
    # The command of step k used the phases before it.
    phase_before = all_obs[:-1, PHASES]
    commanded = np.asarray(tg.extension(jnp.asarray(phase_before), cfg.tg))
    measured = np.asarray(legs.motor_to_leg(jnp.asarray(obs[:, MOTORS]))[1])
    stance = np.asarray(tg.in_stance(jnp.asarray(phase_before), cfg.tg))
    t = dt * np.arange(1, steps + 1)
    window = t <= 2.0 / cfg.tg.frequency  # two TG periods
    png = out / "tg_gait.png"
    plots.plot_tg_gait(png, t[window], commanded[window], measured[window], stance[window])
    files = [str(png)]
    if video:
        from mjx_mbrl.io.render import render_or_warn

        if render_or_warn(out / "tg_gait.mp4", robot.mj_model, qpos, dt):
            files.append(str(out / "tg_gait.mp4"))
    return {
        "steps": steps, "fell": bool(ep.fell),
        "mean_forward_speed": float(obs[:, VEL][:, 0].mean()),
        "base_height_min": float(qpos[:, 2].min()), "base_height_max": float(qpos[:, 2].max()),
        "base_xy_drift": float(np.linalg.norm(qpos[-1, :2] - qpos[0, :2])),
        "files": files,
    }
