"""Table 1: the planner's settings (CEM iterations, smoothing gamma, horizon) through trained models.

Per row the paper marks a chosen setting (5 iterations, gamma 0.5, 450 ms). A row holds when every
setting the paper finds worse than the chosen one by more than 0.1 in return is worse here by more
than its std over seeds; it holds in kind when at least the paper's worst setting is our worst and
the chosen one is within one std of our best."""

from pathlib import Path

from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, STATUSES, Claim, Run, sweep_settings

PAPER = {"iterations": {1: -1.83, 3: -0.95, 5: -0.44, 10: -0.43},
         "gamma": {0.0: -1.38, 0.3: -0.80, 0.5: -0.44, 0.9: -1.65},
         "horizon": {150: -2.44, 300: -0.40, 450: -0.44, 600: -0.68}}  # horizon in ms
CHOSEN = {"iterations": 5, "gamma": 0.5, "horizon": 450}
GAP = 0.1


def row_status(ours: dict, stds: dict, paper: dict, chosen) -> str:
    """ours / stds / paper: setting -> return (mean, std over seeds, the paper's)."""
    paper = {k: x for k, x in paper.items() if k in ours}
    if chosen not in ours or len(paper) < 2:  # a grid of other values (smoke) tests nothing of the paper's
        return NOT_REPRODUCED
    worse = [k for k in paper if paper[chosen] - paper[k] > GAP]
    if all(ours[chosen] - ours[k] > stds[k] for k in worse):
        return HOLDS
    best = max(ours, key=ours.get)
    if min(ours, key=ours.get) == min(paper, key=paper.get) and ours[best] - ours[chosen] <= stds[chosen]:
        return IN_KIND
    return NOT_REPRODUCED


def status(v: dict) -> str:
    """The weakest row's status."""
    rows = [row_status({float(k): x for k, x in v[f"{r}_return"].items()}, {float(k): x for k, x in v[f"{r}_std"].items()},
                       {float(k): x for k, x in PAPER[r].items()}, float(CHOSEN[r])) for r in PAPER]
    return max(rows, key=STATUSES.index)


def summarize(folder: Path) -> dict:
    """From a planner sweep with --each over iterations, gamma and horizon (control steps of 6 ms)."""
    s = sweep_settings(Path(folder) / "sweep")
    base = s.pop("base")
    v = {}
    for row, field, scale in (("iterations", "cem.iterations", 1), ("gamma", "cem.gamma", 1), ("horizon", "cem.horizon", 6)):
        got = {str(base[field] * scale if field in base else CHOSEN[row]): (base["return_mean"], base["return_std"])}
        for name, st in s.items():
            if field in st and name.split("=")[0] in field:
                got[str(st[field] * scale)] = (st["return_mean"], st["return_std"])
        v[f"{row}_return"] = {k: m for k, (m, _) in got.items()}
        v[f"{row}_std"] = {k: d for k, (_, d) in got.items()}
    return v


def _runs(scale: str, preset: str, grids: tuple[str, ...], episodes: int):
    g = [a for x in grids for a in ("--grid", x)]
    return (Run("train", "train", ("--preset", preset)),
            Run("sweep", "sweep", ("--kind", "planner", "--each", *g, "--episodes", str(episodes)), after="train"))


def _ours(v: dict) -> str:
    return "; ".join(f"{r} {max(v[f'{r}_return'], key=v[f'{r}_return'].get)} best" for r in PAPER)


CLAIM = Claim(
    name="table1", title="Planner settings (Table 1)",
    paper="Table 1: returns for CEM iterations 1/3/5/10 (-1.83/-0.95/-0.44/-0.43), gamma 0/0.3/0.5/0.9 "
          "(-1.38/-0.80/-0.44/-1.65), horizon 150/300/450/600 ms (-2.44/-0.40/-0.44/-0.68)",
    criterion="per row: every setting the paper finds worse than its chosen one by > 0.1 is worse here by more than "
              "one std (holds); the paper's worst is our worst and the chosen one within one std of our best (holds in "
              "kind); the weakest row sets the claim's status",
    runs={"smoke": _runs("smoke", "smoke", ("iterations=1,2", "gamma=0,0.9", "horizon=16,32"), 1),
          "laptop": _runs("laptop", "laptop_fast", ("iterations=1,3,5,10", "gamma=0,0.3,0.5,0.9", "horizon=25,50,75,100"), 2),
          "paper": _runs("paper", "paper", ("iterations=1,3,5,10", "gamma=0,0.3,0.5,0.9", "horizon=25,50,75,100"), 5)},
    seeds={"smoke": 2, "laptop": 2, "paper": 5},
    status=status, ours=_ours, summarize=summarize)
