"""Fig. 6a: the final return of the ablations (single-step loss, synchronous control, no TG)
against the full method."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run, sweep_settings

ABLATIONS = {"n=1": "single-step loss", "mode=sync": "sync control", "tg=False": "no TG"}


def summarize(folder: Path) -> dict:
    s = sweep_settings(Path(folder) / "sweep")
    return {"return": {k: s[k]["return_mean"] for k in ("base", *ABLATIONS)},
            "std": {k: s[k]["return_std"] for k in ("base", *ABLATIONS)}}


def status(v: dict) -> str:
    r, sd = v["return"], v["std"]
    worse = [r["base"] - r[k] > sd["base"] for k in ABLATIONS]
    worse_mean = [r["base"] > r[k] for k in ABLATIONS]
    return HOLDS if all(worse) else IN_KIND if sum(worse_mean) >= 2 else NOT_REPRODUCED


def _runs(preset: str):
    return (Run("sweep", "sweep", ("--kind", "learning", "--preset", preset, "--each", "--grid", "n=1",
                                    "--grid", "mode=sync", "--grid", "tg=false")),)


CLAIM = Claim(
    name="fig6a", title="Ablations' final return (Fig. 6a)",
    paper="Fig. 6a: each of the multi-step loss, asynchronous control and the TG improves learning; without the TG the "
          "return is similar but learning less stable",
    criterion="each ablation's last-round return below the full method's by more than the full method's std (holds); "
              "at least two of the three below it in mean (holds in kind)",
    runs={"smoke": _runs("smoke"), "laptop": _runs("laptop"), "paper": _runs("paper")},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=status,
    ours=lambda v: "; ".join(f"{k} {v['return'][k]:.2f}" for k in ("base", *ABLATIONS)),
    summarize=summarize, figure=lambda f: Path(f) / "sweep" / "learning_curves.png")
