"""PNG plots (host side)."""

from __future__ import annotations

import numpy as np

from mjx_mbrl.core import obs as O, tasks
from mjx_mbrl.core.devices import is_primary
from mjx_mbrl.sim import legs, tg

LEG_NAMES = ("front left", "back left", "front right", "back right")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    if is_primary():  # with several processes, process 0 writes the files
        fig.savefig(path, dpi=110)


def plot_tg_gait(path, t, commanded, measured, stance, title="Open-loop TG gait") -> None:
    """Leg extension vs time per leg (paper Fig. 3b). t: (T,); commanded, measured, stance: (T, 4)."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(8, 7), sharex=True)
    for i, ax in enumerate(axes):
        ax.fill_between(t, 0, 1, where=stance[:, i], color="0.85", step="mid",
                        transform=ax.get_xaxis_transform(), label="stance" if i == 0 else None)
        ax.plot(t, commanded[:, i], label="TG command" if i == 0 else None)
        ax.plot(t, measured[:, i], "--", label="measured" if i == 0 else None)
        ax.set_ylabel(f"{LEG_NAMES[i]}\nextension")
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_open_loop(path, t, true, preds: dict, ylabel="forward velocity (m/s)",
                   title="Open-loop prediction on an unseen trajectory") -> None:
    """Predicted vs true signal (paper Fig. 6b). t, true: (T,); preds: label -> (T,)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(t, true, "k", lw=2, label="ground truth")
    for label, p in preds.items():
        ax.plot(t, p, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_learning_curve(path, rows: list[dict]) -> None:
    """Return and mean forward speed per episode, mean and range over seeds (paper Fig. 4b, 6a)."""
    plt = _plt()
    episodes = sorted({r["episode"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, label in [(axes[0], "return", "return (sum of r dt)"), (axes[1], "mean_speed_const",
                                                                         "mean speed after the ramp (m/s)")]:
        vals = [[r[key] for r in rows if r["episode"] == e] for e in episodes]
        mean = np.array([np.mean(v) for v in vals])
        ax.fill_between(episodes, [min(v) for v in vals], [max(v) for v in vals], alpha=0.25)
        ax.plot(episodes, mean, "o-", ms=3)
        explore = [e for e in episodes if any(r["kind"] == "explore" for r in rows if r["episode"] == e)]
        if explore:
            ax.axvspan(min(explore) - 0.5, max(explore) + 0.5, color="0.9", label="exploration")
            ax.legend(fontsize=8)
        ax.set_xlabel("episode")
        ax.set_ylabel(label)
    n_seeds = len({r["seed"] for r in rows})
    fig.suptitle(f"Learning curve ({n_seeds} seed{'s' if n_seeds > 1 else ''}: mean and range)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_speed_tracking(path, cfg, obs, title="Speed tracking, last episode") -> None:
    """Forward speed vs the desired profile (paper Fig. 4b). obs: (T + 1, 18)."""
    plot_speed_profiles(path, cfg, {"forward speed": obs}, title)


def plot_gait(path, cfg, obs, seconds: float = 1.5, title="Gait, last episode") -> None:
    """Swing angle of each leg with its stance phases shaded (paper Fig. 4c), over the last
    `seconds` of an episode. obs: (T + 1, 18)."""
    import jax.numpy as jnp

    plt = _plt()
    dt = cfg.robot.control_dt
    n = min(obs.shape[0] - 1, int(round(seconds / dt)))
    o = obs[-n:]
    t = dt * np.arange(obs.shape[0] - n, obs.shape[0])
    swing = np.asarray(legs.motor_to_leg(jnp.asarray(o[:, O.MOTORS]))[0]) * np.pi / 4  # radians
    stance = np.asarray(tg.in_stance(jnp.asarray(o[:, O.PHASES]), cfg.tg))
    fig, axes = plt.subplots(4, 1, figsize=(8, 6), sharex=True)
    for i, ax in enumerate(axes):
        ax.fill_between(t, 0, 1, where=stance[:, i], color="navy", alpha=0.25, step="mid",
                        transform=ax.get_xaxis_transform(), label="stance" if i == 0 else None)
        ax.plot(t, swing[:, i], color="k", lw=1)
        ax.set_ylabel(f"{LEG_NAMES[i]}\nswing (rad)")
    axes[0].set_title(title)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_xy(path, xy, lengths, title="Base trajectory") -> None:
    """x-y path of the base (paper Fig. 5b). xy: (seeds, T + 1, 2); lengths: (seeds,) valid steps."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for s in range(xy.shape[0]):
        p = xy[s, : int(lengths[s]) + 1]
        ax.plot(p[:, 0], p[:, 1], lw=1.2, label=f"seed {s}")
        ax.plot(p[:1, 0], p[:1, 1], "ko", ms=3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    if xy.shape[0] <= 8:
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _finish(fig, ax, path, xlabel, ylabel, title) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    _plt().close(fig)


def plot_sweep_curves(path, rows: list[dict], names: list[str]) -> None:
    """Return per episode for each setting of a learning sweep, mean and std over seeds (Fig. 6a)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, name in enumerate(names):
        sel = [r for r in rows if r["setting"] == i]
        episodes = sorted({r["episode"] for r in sel})
        vals = [[r["return"] for r in sel if r["episode"] == e] for e in episodes]
        mean, std = np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals])
        ax.plot(episodes, mean, "o-", ms=3, label=name)
        ax.fill_between(episodes, mean - std, mean + std, alpha=0.2)
    _finish(fig, ax, path, "episode", "return (sum of r dt)", "Learning curves per setting (mean and std over seeds)")


def plot_speed_profiles(path, cfg, obs_by_label: dict, title="Speed tracking by MPC mode (seed 0)") -> None:
    """Forward speed of rollouts against the desired profile (Fig. 4b, 6c). obs: (T + 1, 18) each."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    t = None
    for label, obs in obs_by_label.items():
        t = cfg.robot.control_dt * np.arange(obs.shape[0])
        ax.plot(t, obs[:, 0], lw=1, label=label)
    ax.plot(t, np.asarray(tasks.desired_speed(t, cfg.task)), "k--", label="desired")
    _finish(fig, ax, path, "time (s)", "forward speed (m/s)", title)


def plot_swing(path, cfg, obs_by_label: dict, seconds: float = 1.5,
               title="Front-left swing angle during MPC (seed 0, last episode)") -> None:
    """Front-left leg's swing angle over the last `seconds` of several rollouts (Fig. 6d)."""
    import jax.numpy as jnp

    plt = _plt()
    dt = cfg.robot.control_dt
    fig, ax = plt.subplots(figsize=(8, 3.4))
    for label, obs in obs_by_label.items():
        n = min(obs.shape[0] - 1, int(round(seconds / dt)))
        o = obs[-n:]
        swing = np.asarray(legs.motor_to_leg(jnp.asarray(o[:, O.MOTORS]))[0])[:, 0] * np.pi / 4
        ax.plot(dt * np.arange(obs.shape[0] - n, obs.shape[0]), swing, lw=1, label=label)
    _finish(fig, ax, path, "time (s)", "front-left swing (rad)", title)


def plot_baseline_curve(path, rows: list[dict], title="Model-free baseline") -> None:
    """Evaluation return and mean speed after the ramp against environment steps, per seed."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for seed in sorted({r["seed"] for r in rows}):
        sel = [r for r in rows if r["seed"] == seed]
        steps = [max(r["env_steps"], 1) for r in sel]
        axes[0].plot(steps, [r["return"] for r in sel], "o-", ms=3, label=f"seed {seed}")
        axes[1].plot(steps, [np.nan if r["mean_speed_const"] is None else r["mean_speed_const"] for r in sel],
                     "o-", ms=3, label=f"seed {seed}")
    for ax, label in ((axes[0], "return (sum of r dt; a fall = standing still after it)"),
                      (axes[1], "mean speed after the ramp (m/s)")):
        ax.set_xscale("log")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label, fontsize=8)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_sample_efficiency(path, curves: dict, target: float | None = None,
                           title="Sample efficiency on the Minitaur (paper Fig. 7)") -> None:
    """Return against environment steps on a log axis, mean and range over seeds per method.
    curves: name -> (steps (N,), returns (seeds, N), ...), NaN where a seed has no value."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for name, (steps, ret, *_) in curves.items():
        with np.errstate(all="ignore"):
            mean, lo, hi = np.nanmean(ret, 0), np.nanmin(ret, 0), np.nanmax(ret, 0)
        steps = np.asarray(steps, float)
        k = steps > 0  # a log axis has no 0: the untrained evaluations are left out
        ax.plot(steps[k], mean[k], "o-", ms=2.5, label=f"{name} ({ret.shape[0]} seeds)")
        ax.fill_between(steps[k], lo[k], hi[k], alpha=0.2)
    if target is not None:
        ax.axhline(target, color="k", ls=":", lw=1, label="model-based final return")
    ax.set_xscale("log")
    _finish(fig, ax, path, "environment steps (6 ms control steps)", "return (sum of r dt; a fall = standing still)",
            title)


def plot_data_efficiency(path, curves: dict, speed: float, half_steps: int,
                         title="Walking from less data") -> None:
    """Speed after the ramp against control steps collected, median and 10-90% over seeds per
    lever. curves: name -> (steps (E,), speed (seeds, E))."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name, (steps, sp) in curves.items():
        lo, med, hi = np.percentile(sp, [10, 50, 90], axis=0)
        (line,) = ax.plot(steps, med, label=f"{name} ({sp.shape[0]} seeds)")
        ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.15)
    ax.axhline(speed, color="k", lw=0.8, ls="--")
    ax.axvline(half_steps, color="gray", lw=0.8, ls=":")
    _finish(fig, ax, path, "control steps collected", "speed after the ramp (m/s): median, 10-90%", title)


def plot_transfer(path, scratch, adapted: dict, zero_shot: dict, speed: float,
                  title="MJX -> PyBullet's Minitaur") -> None:
    """PyBullet speed after the ramp per PyBullet episode: from scratch (one run's speeds (E,)),
    adapted runs (name -> speeds (seeds, E), mean +- sd) and zero-shot drives ("[prior ]clock" ->
    speeds)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(np.arange(1, len(scratch) + 1), scratch, color="gray", label="PyBullet from scratch (seed 0)")
    for name, sp in adapted.items():
        x, m, sd = np.arange(1, sp.shape[1] + 1), sp.mean(0), sp.std(0)
        (line,) = ax.plot(x, m, marker="o", label=f"MJX prior, {name} ({sp.shape[0]} seeds)")
        ax.fill_between(x, m - sd, m + sd, color=line.get_color(), alpha=0.2)
    for (clock, sp), mark in zip(zero_shot.items(), "s^Dvpo"):
        ax.errorbar([1], [np.mean(sp)], yerr=[np.std(sp)], fmt=mark, color="k", capsize=3,
                    label=f"zero-shot, {clock} clock ({len(sp)} seeds)")
    ax.axhline(speed, color="k", lw=0.8, ls="--")
    _finish(fig, ax, path, "PyBullet episodes", "speed after the ramp (m/s)", title)
