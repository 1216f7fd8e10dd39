"""The sweepable config fields, as one table: `sweep` parses grids, pads shapes, labels settings and
heads table.md from it; the CLI's --help lists it. Plain data, so reading it imports no JAX."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    """A sweepable config field: the one table that parsing, padding, labels, tables and --help read."""

    alias: str
    name: str  # section.field
    title: str  # its column or row head in table.md
    help: str
    shaped: bool = False  # changes array shapes: run padded to the grid's largest and masked
    learning_only: bool = False  # changes how the model is trained: --kind learning only


FIELDS = (
    Field("n", "model.multi_step", "loss steps n", "loss steps (1: single-step loss)", shaped=True, learning_only=True),
    Field("gamma", "cem.gamma", "smoothing gamma", "CEM noise smoothing in [0, 1)"),
    Field("horizon", "cem.horizon", "horizon (ms)", "CEM horizon in control steps (6 ms each: 75 = 450 ms)",
          shaped=True),
    Field("iterations", "cem.iterations", "# iterations", "CEM iterations", shaped=True),
    Field("mode", "mpc.mode", "MPC mode", "ideal | sync | async"),
    Field("tg", "tg.enabled", "TG", "true | false (false: plan leg poses directly)", learning_only=True),
    Field("obs_delay", "sim.obs_delay", "observation delay (steps)",
          "observation delay, control steps (rough simulator)", shaped=True),
    Field("motor_model", "sim.motor_model", "motor model", "true | false: DC-motor torque-speed limits"),
    Field("noise_vel", "sim.noise_vel", "velocity noise (m/s)", "observation noise std, m/s"),
    Field("noise_rpy", "sim.noise_rpy", "attitude noise (rad)", "observation noise std, rad"),
    Field("noise_motor", "sim.noise_motor", "motor angle noise (rad)", "observation noise std, rad"),
)
BY_NAME = {f.name: f for f in FIELDS}
ALIASES = {f.alias: f.name for f in FIELDS}
SWEEPABLE = tuple(BY_NAME)
ALIAS_OF = {f.name: f.alias for f in FIELDS}
SHAPED = tuple(f.name for f in FIELDS if f.shaped)
LEARNING_ONLY = tuple(f.name for f in FIELDS if f.learning_only)


def fields_help() -> str:
    """The sweepable fields for --help, from FIELDS."""
    width = max(len(f"{f.alias} = {f.name}") for f in FIELDS)
    return "\n".join(f"  {f'{f.alias} = {f.name}':<{width}}  {f.help}" + ("  [learning only]" if f.learning_only else "")
                     for f in FIELDS)
