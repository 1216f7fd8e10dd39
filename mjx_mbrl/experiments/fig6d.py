"""Fig. 6d: the trajectory generator makes the commands smooth and learning stable."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, sweep_settings

RATIO = 1.5


def summarize(folder: Path) -> dict:
    s = sweep_settings(Path(folder) / "sweep")
    b, n = s["base"], s["tg=False"]
    return {"smoothness_tg": b["smoothness_mean"], "smoothness_no_tg": n["smoothness_mean"],
            "falls_tg": b["falls"], "falls_no_tg": n["falls"], "return_tg": b["return_mean"], "return_no_tg": n["return_mean"]}


def status(v: dict) -> str:
    smoother = v["smoothness_no_tg"] > RATIO * v["smoothness_tg"]
    steadier = v["falls_no_tg"] > v["falls_tg"]
    return HOLDS if smoother and steadier else IN_KIND if smoother or steadier else NOT_REPRODUCED


def _runs(preset: str):
    return (Run("sweep", "sweep", ("--kind", "learning", "--preset", preset, "--each", "--grid", "tg=false")),)


CLAIM = Claim(
    name="fig6d", title="The trajectory generator (Fig. 6d)",
    paper="Fig. 6d: without the TG the swing angle is jerky and learning less stable; the returns are similar",
    criterion=f"without the TG the commands' mean squared change per step is more than {RATIO}x the TG's and more "
              "episodes fall (holds); one of the two (holds in kind)",
    runs={"smoke": _runs("smoke"), "laptop": _runs("laptop"), "paper": _runs("paper")},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=status,
    ours=lambda v: (f"{v['smoothness_no_tg'] / v['smoothness_tg']:.1f}x less smooth, falls {v['falls_no_tg']} vs "
                    f"{v['falls_tg']}"),
    summarize=summarize, figure=lambda f: Path(f) / "sweep" / "fig6d_swing.png")
