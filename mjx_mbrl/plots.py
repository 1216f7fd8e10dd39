"""PNG plots (host side)."""

from __future__ import annotations

import numpy as np

LEG_NAMES = ("front left", "back left", "front right", "back right")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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
    fig.savefig(path, dpi=110)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
