"""Paper Fig. 7: return against environment steps for the model-based learner (a `train` run) and
the model-free baselines (`baseline` runs), and the steps each needs to first reach the model-based
learner's final return and a mean speed of 0.55 m/s after the ramp.

    python -m mjx_mbrl.experiments.fig7 --mb runs/paper --ppo runs/ppo_s0 runs/ppo_s1 \
        --sac runs/sac_s0 --out runs/fig7

Returns are compared as the Brax environment sums them: a fall scores as standing still for the
rest of the episode (`tasks.fall_penalty`); the model-based rows get the same adjustment. Curves
are means over seeds (each baseline folder's seeds count as seeds; a seed's curve is interpolated
in log steps and ends at its last evaluation); see the table's heading for how thresholds are read.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mjx_mbrl.baselines import brax_train as baselines
from mjx_mbrl.io import plots
from mjx_mbrl.io import results
from mjx_mbrl.core.config import preset

SPEED = 0.55


def _rows(folder: Path) -> list[dict]:
    return [json.loads(l) for l in (folder / "metrics.jsonl").read_text().splitlines() if l.strip()]


def mb_curve(folder: Path, cfg):
    """(env steps (E,), return per seed (S, E), speed per seed (S, E)) of a `train` run."""
    rows = _rows(folder)
    seeds, episodes = sorted({r["seed"] for r in rows}), sorted({r["episode"] for r in rows})
    get = {(r["seed"], r["episode"]): r for r in rows}
    ret = np.array([[baselines.fall_return(cfg, get[s, e]["return"], get[s, e]["length"], get[s, e]["fell"])
                     for e in episodes] for s in seeds])
    speed = np.array([[get[s, e]["mean_speed_const"] for e in episodes] for s in seeds])
    steps = np.array([np.mean([get[s, e]["env_steps"] for s in seeds]) for e in episodes])
    return steps, ret, speed


def baseline_runs(folders: list[Path]) -> list[tuple]:
    """[(env steps (N,), return (N,), speed (N,))] per seed of the folders (each folder's seeds)."""
    runs = []
    for f in folders:
        rows = _rows(f)
        for s in sorted({r["seed"] for r in rows}):
            sel = sorted((r for r in rows if r["seed"] == s), key=lambda r: r["env_steps"])
            runs.append(tuple(np.array([np.nan if r[k] is None else r[k] for r in sel], float)
                              for k in ("env_steps", "return", "mean_speed_const")))
    return runs


def on_grid(runs: list[tuple]):
    """Seeds' curves on the union of their evaluation steps (linear in log steps, NaN past a seed's
    last evaluation): (steps (N,), return (S, N), speed (S, N))."""
    grid = np.unique(np.concatenate([r[0] for r in runs]))
    x = np.log1p(grid)
    interp = lambda st, v: np.where(grid <= st[-1], np.interp(x, np.log1p(st), v), np.nan)
    return grid, np.stack([interp(r[0], r[1]) for r in runs]), np.stack([interp(r[0], r[2]) for r in runs])


def first_reach(steps, values, threshold):
    """Steps of the first point at or above `threshold`, else None."""
    hit = np.nonzero(np.asarray(values) >= threshold)[0]
    return float(steps[hit[0]]) if hit.size else None


def summarise(runs: list[tuple], target: float) -> dict:
    """Per seed: steps run, final return, first steps at the target return and at SPEED m/s."""
    seeds = [{"steps_run": float(st[-1]), "final_return": round(float(ret[-1]), 3),
              "best_return": round(float(np.nanmax(ret)), 3),
              "steps_to_mb_final_return": first_reach(st, ret, target),
              "steps_to_speed": first_reach(st, sp, SPEED)} for st, ret, sp in runs]
    out = {"seeds": len(seeds), "per_seed": seeds}
    for key in ("steps_to_mb_final_return", "steps_to_speed"):
        hits = [s[key] for s in seeds if s[key] is not None]
        out[key] = float(np.median(hits)) if hits else None
        out[key.replace("steps_to", "reached")] = len(hits)
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mb", type=Path, required=True, help="a `mjx-mbrl train` run folder")
    p.add_argument("--ppo", type=Path, nargs="*", default=[], help="`mjx-mbrl baseline --algo ppo` folders")
    p.add_argument("--sac", type=Path, nargs="*", default=[], help="`mjx-mbrl baseline --algo sac` folders")
    p.add_argument("--preset", default="paper", help="the preset the runs used (default: paper)")
    p.add_argument("--out", type=Path, default=Path("runs/fig7"))
    args = p.parse_args(argv)
    cfg = preset(args.preset)
    mb_steps, mb_ret, mb_speed = mb_curve(args.mb, cfg)
    target = float(mb_ret[:, -1].mean())
    mb = {"seeds": int(mb_ret.shape[0]), "per_seed": [],
          "steps_to_mb_final_return": first_reach(mb_steps, mb_ret.mean(0), target),
          "steps_to_speed": first_reach(mb_steps, mb_speed.mean(0), SPEED),
          "max_steps": float(mb_steps[-1]), "final_return": round(target, 3)}
    mb["reached_mb_final_return"] = mb["reached_speed"] = mb["seeds"]
    curves = {"model-based (this project)": (mb_steps, mb_ret)}
    table = {"model-based (this project)": mb}
    for name, folders in (("PPO (Brax)", args.ppo), ("SAC (Brax)", args.sac)):
        if folders:
            runs = baseline_runs(folders)
            curves[name] = on_grid(runs)[:2]
            table[name] = summarise(runs, target)
            table[name]["max_steps"] = max(r[0][-1] for r in runs)
    for row in table.values():
        for key in ("steps_to_mb_final_return", "steps_to_speed"):
            ref = mb[key]
            row[key.replace("steps_to", "ratio")] = round(row[key] / ref, 1) if row[key] and ref else None
    args.out.mkdir(parents=True, exist_ok=True)
    plots.plot_sample_efficiency(args.out / "fig7.png", curves, target)
    lines = [f"Thresholds: the model-based learner's final return {target:.3f} (mean of its {mb['seeds']} seeds' "
             f"last episodes) and {SPEED} m/s mean speed after the ramp. Model-based: first episode where its "
             f"mean over seeds reaches them; baselines: median over the seeds that reached them (first "
             f"evaluation at or above), ratio to the model-based steps.", "",
             "| method | seeds | most steps run | steps to MB final return (seeds reaching) | ratio | "
             f"steps to {SPEED} m/s (seeds reaching) | ratio |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    fmt = lambda v, n, of: f"{v:,.0f} ({n}/{of})" if v else f"not reached (0/{of})"
    for name, r in table.items():
        lines.append(f"| {name} | {r['seeds']} | {r['max_steps']:,.0f} | "
                     f"{fmt(r['steps_to_mb_final_return'], r['reached_mb_final_return'], r['seeds'])} | "
                     f"{r['ratio_mb_final_return'] or '-'} | "
                     f"{fmt(r['steps_to_speed'], r['reached_speed'], r['seeds'])} | {r['ratio_speed'] or '-'} |")
    results.write_text(args.out / "fig7_table.md", "\n".join(lines) + "\n")
    result = {"target_return": round(target, 4), "speed_threshold": SPEED, "methods": table}
    results.write_text(args.out / "fig7.json", json.dumps(result, indent=1))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main()


# --- the claim ------------------------------------------------------------------------------------
from mjx_mbrl.experiments.spec import HOLDS, IN_KIND, NOT_REPRODUCED, Claim, Run  # noqa: E402


def claim_summarize(folder: Path) -> dict:
    folder = Path(folder)
    res = main(["--mb", str(folder / "train"), "--ppo", str(folder / "ppo"), "--sac", str(folder / "sac"),
                "--preset", (folder / "preset.txt").read_text().strip() if (folder / "preset.txt").exists() else "paper",
                "--out", str(folder / "fig7")])
    m = res["methods"]
    return {"ppo_ratio_speed": m["PPO (Brax)"]["ratio_speed"], "sac_ratio_speed": m["SAC (Brax)"]["ratio_speed"]}


def claim_status(v: dict) -> str:
    p, s = v.get("ppo_ratio_speed"), v.get("sac_ratio_speed")
    if p is None or s is None:
        return NOT_REPRODUCED
    return HOLDS if p >= 100 and s >= 5 else IN_KIND if p > 1 and s > 1 else NOT_REPRODUCED


def _runs(preset: str, ppo: int, sac: int):
    return (Run("train", "train", ("--preset", preset)),
            Run("ppo", "baseline", ("--algo", "ppo", "--steps", str(ppo), "--preset", preset)),
            Run("sac", "baseline", ("--algo", "sac", "--steps", str(sac), "--preset", preset)))


CLAIM = Claim(
    name="fig7", title="Model-free baselines (Fig. 7)",
    paper="Fig. 7: PPO needs nearly 1000x and SAC an order of magnitude more samples than the model-based learner; both less stable",
    criterion="steps to 0.55 m/s after the ramp (median over the seeds that reach it) against the model-based "
              "learner's: PPO >= 100x and SAC >= 5x (holds); both > 1x (holds in kind)",
    runs={"smoke": _runs("smoke", 20000, 2000), "laptop": _runs("laptop", 2000000, 200000),
          "paper": _runs("paper", 40000000, 1000000)},
    seeds={"smoke": 1, "laptop": 1, "paper": 3},
    status=claim_status,
    ours=lambda v: f"PPO {v['ppo_ratio_speed']:,.0f}x, SAC {v['sac_ratio_speed']:,.0f}x the steps to 0.55 m/s",
    summarize=claim_summarize, figure=lambda f: Path(f) / "fig7" / "fig7.png")
