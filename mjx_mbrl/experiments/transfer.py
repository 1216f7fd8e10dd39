"""MJX -> PyBullet: the zero-shot drives and the adapted runs of the transfer claim's runs
against PyBullet from scratch: PyBullet speed after the ramp per PyBullet episode (mean and spread
over seeds), a table, and the transfer criterion per seed (>= 0.55 m/s at the 6th PyBullet episode with no
fall in any adapted episode, and a 9th-episode return at least the from-scratch run's 36th).

    python -m mjx_mbrl.experiments.transfer --zeroshot runs/transfer/zeroshot.jsonl \
        --adapt prior36='runs/transfer/prior36_*' --scratch docs/results/pybullet/pybullet_laptop_cpu --out runs/transfer

Writes transfer.png, transfer.md and transfer.json to --out.
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np

from mjx_mbrl.io import plots, results

SPEED, WITHIN, AFTER = 0.55, 6, 9


def _rows(path: Path) -> list[dict]:
    path = path / "metrics.jsonl" if path.is_dir() else path
    return [json.loads(l) for l in path.read_text().splitlines() if l.strip()]


def adapted(folders: list[Path]) -> dict:
    """Per seed (folder): speeds, returns and falls of its PyBullet episodes, in order."""
    runs = [sorted(_rows(f), key=lambda r: r["episode"]) for f in folders]
    return {"speed": np.array([[r["mean_speed_const"] for r in rs] for rs in runs]),
            "return": np.array([[r["return"] for r in rs] for rs in runs]),
            "fell": np.array([[r["fell"] for r in rs] for rs in runs])}


def goal(run: dict, scratch_return: float) -> list[bool]:
    """Per seed: walks at the WITHIN-th episode, no fall in any, AFTER-th return >= scratch's last."""
    s, r, f = run["speed"], run["return"], run["fell"]
    return [bool(s[i, WITHIN - 1] >= SPEED and not f[i].any() and r[i, AFTER - 1] >= scratch_return)
            for i in range(len(s))]


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--zeroshot", action="append", default=[], metavar="[NAME=]FILE",
                   help="zeroshot.jsonl of transfer.sh (one `drive` result per line); NAME labels its prior")
    p.add_argument("--adapt", action="append", default=[], metavar="NAME=GLOB", help="adapted run folders (one per seed)")
    p.add_argument("--scratch", type=Path, required=True, help="a `train --robot pybullet` run from scratch")
    p.add_argument("--out", type=Path, default=Path("runs/transfer"))
    a = p.parse_args(argv)
    scratch = sorted(_rows(a.scratch), key=lambda r: r["episode"])
    res = {"scratch": {"episodes": len(scratch), "last_speed": scratch[-1]["mean_speed_const"],
                       "last_return": scratch[-1]["return"], "falls": sum(r["fell"] for r in scratch)}}
    lines = ["| start | seeds | PyBullet episodes | speed after the ramp (m/s), mean +- sd: ep. 1-3 / 4-6 / 7-9 "
             "| falls | return at ep. 9 | goal met |", "| --- | ---: | ---: | --- | ---: | ---: | ---: |"]
    sc = res["scratch"]
    lines.append(f"| from scratch (1 seed) | 1 | {sc['episodes']} | last: {sc['last_speed']:.3f} | {sc['falls']} | "
                 f"{sc['last_return']:.3f} (ep. {sc['episodes']}) | - |")
    for arg in a.zeroshot:
        name, sep, path = arg.rpartition("=")
        drives = _rows(Path(path))
        for clock in ("virtual", "wall"):
            d = [r for r in drives if r["clock"] == clock]
            if d:
                key = f"zero-shot {name + ' ' if name else ''}{clock}"
                sp, rt = np.array([r["mean_speed_const"] for r in d]), np.array([r["return"] for r in d])
                res[key] = {"prior": name, "clock": clock, "seeds": len(d), "speed": sp.tolist(), "return": rt.tolist(),
                            "falls": sum(r["fell"] for r in d)}
                lines.append(f"| zero-shot{', ' + name if name else ''}, {clock} clock | {len(d)} | 1 | "
                             f"{sp.mean():.3f} +- {sp.std():.3f} | {res[key]['falls']} | {rt.mean():.3f} (ep. 1) | - |")
    runs = {}
    for arg in a.adapt:
        name, sep, pattern = arg.partition("=")
        folders = sorted(Path(f) for f in glob.glob(pattern))
        if not sep or not folders:
            p.error(f"--adapt {arg!r}: expected NAME=GLOB matching run folders")
        run = runs[name] = adapted(folders)
        n, e = run["speed"].shape
        met = goal(run, sc["last_return"]) if e >= AFTER else []
        chunks = [run["speed"][:, i:i + 3] for i in range(0, e, 3)]
        res[name] = {"seeds": n, "episodes": e, "speed": run["speed"].tolist(), "return": run["return"].tolist(),
                     "falls": int(run["fell"].sum()), "goal_met": sum(met)}
        lines.append(f"| {name} | {n} | {e} | " + " / ".join(f"{c.mean():.3f} +- {c.std():.3f}" for c in chunks)
                     + f" | {int(run['fell'].sum())} | {run['return'][:, -1].mean():.3f} | {sum(met)}/{n} |")
    a.out.mkdir(parents=True, exist_ok=True)
    results.write_json(a.out / "transfer.json", res)
    results.write_text(a.out / "transfer.md", "\n".join(lines) + "\n")
    zero_shot = {f"{v['prior'] + ', ' if v['prior'] else ''}{v['clock']}": v["speed"]
                 for k, v in res.items() if k.startswith("zero-shot ")}
    plots.plot_transfer(a.out / "transfer.png", [r["mean_speed_const"] for r in scratch],
                        {n: r["speed"] for n, r in runs.items()}, zero_shot, SPEED)
    print("\n".join(lines))
    return res


if __name__ == "__main__":
    main()


# --- the claim ------------------------------------------------------------------------------------
from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run  # noqa: E402

NEED = 4  # of 5 seeds


def claim_status(v: dict) -> str:
    met = v["goal_met"]
    return HOLDS if met >= NEED else IN_KIND if met >= NEED - 1 else NOT_REPRODUCED


def _runs(preset: str):
    adapt = ("--robot", "pybullet", "--preset", preset, "--prior-episodes", "36", "--set", "buffer.capacity=45",
             "--set", "explore.episodes=0", "--set", "loop.total_episodes=9")
    return (Run("mjx", "train", ("--preset", preset)),
            Run("zeroshot", "drive", ("--robot", "pybullet", "--virtual"), seeds=False, after="mjx"),
            *(Run(f"adapt_{k}", "train", (*adapt, "--init-from", "{out}/mjx", "--init-run", str(k), "--seed", str(k)),
                  seeds=False) for k in range(5)))


CLAIM = Claim(
    name="transfer", title="From MJX to PyBullet's Minitaur", in_paper=False,
    paper="not a figure of the paper (it went from PyBullet to the robot); the project's test of a simulator gap",
    criterion=f"adapted on 9 PyBullet episodes: >= 0.55 m/s at the 6th, no fall in any, the 9th return at least the "
              f"from-scratch run's 36th, for {NEED} of 5 seeds (holds); for {NEED - 1} (holds in kind)",
    runs={"laptop": _runs("laptop"), "paper": _runs("paper")},
    seeds={"laptop": 5, "paper": 5},
    status=claim_status, ours=lambda v: f"{v['goal_met']}/5 seeds meet the goal")
