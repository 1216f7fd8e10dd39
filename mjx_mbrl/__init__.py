"""mjx_mbrl: model-based RL for the Minitaur (Yang et al., CoRL 2019) on MuJoCo MJX.

The public API (imported on first use, so that `import mjx_mbrl` stays light):

    Config, preset, PRESETS      frozen config with presets paper / paper_sim / laptop / laptop_fast / fast / fast_sim / smoke
    Robot, nominal_action        the MJX Minitaur: pure reset / step / observe; the TG's nominal action
    build_model                  the learned dynamics model a config describes
    Options                      how a run is hosted: out, resume, progress, video, seed, on_saved, tensorboard
    train(cfg, seeds, opts)      the learning loop for `seeds` vmapped seeds -> metrics rows
    sweep_learning, sweep_planner, parse_grid
                                 ablation sweeps over the sweepable fields (run/fields.py)
    zero_shot(path, task, ...)   a trained run's models planning for another task
    load_run(path)               (config, every seed's RunState, RunMeta) from a checkpoint alone
    register_task, get_task      the task registry (named reward terms)
    MinitaurEnv, brax_compat     the robot as a brax.envs.Env (PPO / SAC baselines); brax 0.14.2's JAX fix

Layers (each imports only from those before it; tests/test_structure.py):
core < sim < model < plan < learn < io < run < baselines < cli.
"""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when it is first imported; headless Linux needs EGL.
if _sys.platform.startswith("linux") and not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

_API = {
    "Config": ("mjx_mbrl.core.config", "Config"),
    "preset": ("mjx_mbrl.core.config", "preset"),
    "PRESETS": ("mjx_mbrl.core.config", "PRESETS"),
    "ConfigError": ("mjx_mbrl.core.errors", "ConfigError"),
    "Robot": ("mjx_mbrl.sim.robot", "Robot"),
    "nominal_action": ("mjx_mbrl.sim.tg", "nominal_action"),
    "build_model": ("mjx_mbrl.model.network", "build"),
    "brax_compat": ("mjx_mbrl.baselines.brax_train", "brax_compat"),
    "Options": ("mjx_mbrl.run.host", "Options"),
    "train": ("mjx_mbrl.run.runner", "run"),
    "load_run": ("mjx_mbrl.run.runner", "load_run"),
    "sweep_learning": ("mjx_mbrl.run.sweep", "learning"),
    "sweep_planner": ("mjx_mbrl.run.sweep", "planner"),
    "parse_grid": ("mjx_mbrl.run.sweep", "parse_grid"),
    "zero_shot": ("mjx_mbrl.run.zeroshot", "zero_shot"),
    "register_task": ("mjx_mbrl.core.tasks", "register"),
    "get_task": ("mjx_mbrl.core.tasks", "get"),
    "MinitaurEnv": ("mjx_mbrl.baselines.brax_env", "MinitaurEnv"),
}
__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        import importlib

        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mjx_mbrl' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))
