"""Paper Fig. 7: return against environment steps for the model-based learner (a `train` run) and
the model-free baselines (`baseline` runs), and the steps each needs to first reach the model-based
learner's final return and a mean speed of 0.55 m/s after the ramp.

    python experiments/fig7_sample_efficiency.py --mb runs/paper --ppo runs/ppo_s0 runs/ppo_s1 \
        --sac runs/sac_s0 --out runs/fig7

Returns are compared as the Brax environment sums them: a fall scores as standing still for the
rest of the episode (`tasks.fall_penalty`); the model-based rows get the same adjustment. Curves
are means over seeds (each baseline folder's seeds count as seeds); a method "reaches" a threshold
at the first point where its mean curve does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mjx_mbrl import baselines, plots
from mjx_mbrl.config import preset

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


def baseline_curve(folders: list[Path]):
    """(env steps (N,), return (S, N), speed (S, N)) over every seed of the folders, NaN where a
    seed's run stopped before that evaluation."""
    runs = []
    for f in folders:
        rows = _rows(f)
        for s in sorted({r["seed"] for r in rows}):
            runs.append({r["env_steps"]: r for r in rows if r["seed"] == s})
    steps = sorted(set().union(*runs))
    pick = lambda run, n, k: np.nan if n not in run or run[n][k] is None else run[n][k]
    return (np.array(steps, float), np.array([[pick(r, n, "return") for n in steps] for r in runs]),
            np.array([[pick(r, n, "mean_speed_const") for n in steps] for r in runs]))


def first_reach(steps, values, threshold):
    """Steps at the first point where the mean over seeds reaches `threshold`, else None."""
    with np.errstate(all="ignore"):
        mean = np.nanmean(values, axis=0)
    hit = np.nonzero(mean >= threshold)[0]
    return float(steps[hit[0]]) if hit.size else None


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mb", type=Path, required=True, help="a `mjx-mbrl train` run folder")
    p.add_argument("--ppo", type=Path, nargs="*", default=[], help="`mjx-mbrl baseline --algo ppo` folders")
    p.add_argument("--sac", type=Path, nargs="*", default=[], help="`mjx-mbrl baseline --algo sac` folders")
    p.add_argument("--preset", default="paper", help="the preset the runs used (default: paper)")
    p.add_argument("--out", type=Path, default=Path("runs/fig7"))
    args = p.parse_args(argv)
    cfg = preset(args.preset)
    curves = {"model-based (this project)": mb_curve(args.mb, cfg)}
    if args.ppo:
        curves["PPO (Brax)"] = baseline_curve(args.ppo)
    if args.sac:
        curves["SAC (Brax)"] = baseline_curve(args.sac)
    mb_steps, mb_ret, _ = curves["model-based (this project)"]
    target = float(mb_ret[:, -1].mean())
    table, ref = {}, {}
    for name, (steps, ret, speed) in curves.items():
        with np.errstate(all="ignore"):
            final = float(np.nanmean(ret[:, -1]))
            best = float(np.nanmax(np.nanmean(ret, axis=0)))
        row = {"seeds": int(ret.shape[0]), "max_steps": float(steps[-1]), "final_return": round(final, 3),
               "best_mean_return": round(best, 3),
               "steps_to_mb_final_return": first_reach(steps, ret, target),
               f"steps_to_{SPEED}_m_s": first_reach(steps, speed, SPEED)}
        table[name] = row
    for key in ("steps_to_mb_final_return", f"steps_to_{SPEED}_m_s"):
        ref[key] = table["model-based (this project)"][key]
        for row in table.values():
            row[key.replace("steps_to", "ratio")] = (round(row[key] / ref[key], 1) if row[key] and ref[key] else None)
    args.out.mkdir(parents=True, exist_ok=True)
    plots.plot_sample_efficiency(args.out / "fig7.png", curves, target)
    lines = [f"Threshold: the model-based learner's final return {target:.3f} (mean of {mb_ret.shape[0]} seeds' "
             f"last episodes), and {SPEED} m/s mean speed after the ramp.", "",
             "| method | seeds | steps run | final return | steps to MB final return | ratio | "
             f"steps to {SPEED} m/s | ratio |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    fmt = lambda v, run: f"{v:,.0f}" if v else f"not reached in {run:,.0f}"
    for name, r in table.items():
        lines.append(f"| {name} | {r['seeds']} | {r['max_steps']:,.0f} | {r['final_return']} | "
                     f"{fmt(r['steps_to_mb_final_return'], r['max_steps'])} | {r['ratio_to_mb_final_return'] or '-'} | "
                     f"{fmt(r[f'steps_to_{SPEED}_m_s'], r['max_steps'])} | {r[f'ratio_to_{SPEED}_m_s'] or '-'} |")
    (args.out / "fig7_table.md").write_text("\n".join(lines) + "\n")
    result = {"target_return": round(target, 4), "methods": table}
    (args.out / "fig7.json").write_text(json.dumps(result, indent=1))
    print("\n".join(lines))
    return result


if __name__ == "__main__":
    main()
