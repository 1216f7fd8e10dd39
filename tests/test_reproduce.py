"""`mjx-mbrl reproduce`: every claim's runs at every scale are commands the real parser takes, in
an order where a checkpoint is written before it is read; a claim's summary of the shared smoke
run equals what its rows say; every claim's summary and figure of its smoke-scale run folders (built
from the shared smoke run and the verbs' writers) are their known answers and a PNG; --dry-run
prints and runs nothing."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mjx_mbrl import experiments
from mjx_mbrl.cli import main as cli
from mjx_mbrl.cli import reproduce
from mjx_mbrl.core.config import Config
from mjx_mbrl.experiments import fig4, less_data, spec
from mjx_mbrl.io import plots, results


@pytest.mark.parametrize("name", experiments.MODULES)
def test_every_run_of_a_claim_is_a_valid_command(name, tmp_path):
    claim = experiments.get(name)
    parser = cli.build_parser()
    for scale in claim.runs:
        written = set()
        for run, argv in reproduce.commands(claim, scale, tmp_path, None, False):
            args = parser.parse_args(argv)  # exits (fails the test) on a bad flag or value
            assert args.verb == run.verb
            if run.after is not None:
                assert run.after in written, f"{name} {scale}: {run.folder} reads {run.after} before it is run"
                assert str(args.checkpoint) == str(tmp_path / run.after)
            if run.verb != "drive":
                assert str(args.out) == str(tmp_path / run.folder)
            written.add(run.folder)


def test_dry_run_prints_the_commands_and_writes_nothing(tmp_path, capsys):
    assert cli.main(["reproduce", "table1", "--scale", "smoke", "--dry-run", "--out", str(tmp_path / "r")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("mjx-mbrl train --preset smoke --seeds 2 --out ")
    assert lines[1].startswith("mjx-mbrl sweep --kind planner --each ") and f"--checkpoint {tmp_path}/r/table1/train" in lines[1]
    assert len(lines) == 2 and not (tmp_path / "r").exists()


def test_smoke_run_summaries_equal_their_rows(smoke_run, tmp_path):
    """fig4 and less_data read the shared smoke run as `reproduce` leaves it (DIR/NAME/train)."""
    out, rows = smoke_run
    shutil.copytree(out, tmp_path / "train", ignore=shutil.ignore_patterns("checkpoints*", ".lock"))
    last = {}
    for r in rows:
        if r["episode"] >= last.get(r["seed"], {"episode": -1})["episode"]:
            last[r["seed"]] = r
    v = fig4.summarize(tmp_path)
    assert v["speed_per_seed"] == [last[s]["mean_speed_const"] for s in sorted(last)]
    assert v["return_per_seed"] == [last[s]["return"] for s in sorted(last)]  # speeds are 0 at smoke sizes
    assert v["falls"] == sum(bool(last[s]["fell"]) for s in last)
    assert fig4.CLAIM.status(v) in spec.STATUSES
    w = less_data.claim_summarize(tmp_path)
    assert w["seeds"] == 2 and w["walking_at_last"] == sum(less_data.walks(last[s]) for s in last)
    json.dumps(v), json.dumps(w)  # a summary is JSON


# -- every claim's summary and figure at smoke scale, on run folders of known answers ---------------
#
# Each builder lays out DIR as `reproduce NAME --scale smoke` leaves it (DIR/FOLDER per run) and
# returns the values the claim's `summarize` must read off it. The folders come from the shared
# smoke run (its rows, figures and rollout, with chosen speeds, returns and falls written into the
# rows) and from the verbs' own writers fed chosen numbers: the row writer (`results.episode_rows`),
# the sweep's tables (`sweep._final_rows`, `sweep._write_outputs`) and figures, the zero-shot verb
# (its episodes taken from the smoke run's rollout), the baselines' evaluation row (`eval_row`), a
# drive's printed record (kept by `reproduce.run_one`).
# The expected values are computed here from the chosen numbers, not by the writers.

SMOKE_EPISODES = Config.smoke().loop.total_episodes  # 4: episode 0 explores, 1-3 are the last round


def _smoke_rows(smoke_run, **per_seed_episode):
    """The smoke run's rows with fields set: field -> {(seed, episode): value} (others kept)."""
    _, rows = smoke_run
    out = [dict(r) for r in rows]
    for r in out:
        for k, table in per_seed_episode.items():
            if (r["seed"], r["episode"]) in table:
                r[k] = table[r["seed"], r["episode"]]
    return out


def _train(dst, smoke_run, rows):
    """A train folder: the smoke run's files (figures, rollout) and these rows."""
    shutil.copytree(smoke_run[0], dst, ignore=shutil.ignore_patterns("checkpoints*", ".lock", "tensorboard"))
    results.write_jsonl(dst / "metrics.jsonl", rows)
    return dst


def _grid_table(values):
    """{seed: [v per episode]} -> {(seed, episode): v}."""
    return {(s, e): v for s, vs in values.items() for e, v in enumerate(vs)}


def _sweep(dst, smoke_run, name, final, fig6b=None):
    """The folder of claim NAME's smoke sweep as `sweep` writes it, its grid parsed from the claim's
    own command over the base config the verb uses (the preset's; a planner sweep's: the smoke
    train run's). final[setting name] = {metric: [per seed]} in every episode the sweep's table
    reads (a learning sweep's last round, a planner sweep's every episode), the metric 100 worse
    in the others; final[name]["fell"]: [per seed] how many of those episodes fell."""
    from mjx_mbrl.core.config import preset
    from mjx_mbrl.run import sweep

    (args,) = [cli.build_parser().parse_args(a) for r, a in
               reproduce.commands(experiments.get(name), "smoke", dst.parent, None, False) if r.folder == dst.name]
    kind = args.kind
    base = Config.smoke() if kind == "planner" else preset(args.preset).override(args.set)
    grid = sweep.parse_grid(base.validate(), args.grid, kind, args.each)
    episodes = args.episodes if kind == "planner" else SMOKE_EPISODES
    names = [grid.name(i) for i in range(len(grid.settings))]
    assert sorted(names) == sorted(final), names
    labels = sweep._batch(grid, list(range(len(names))), 2, 0)[2]
    read = [e >= SMOKE_EPISODES - Config.smoke().loop.episodes_per_round if kind == "learning" else True
            for e in range(episodes)]
    m = {k: np.zeros((len(labels), episodes)) for k in results.METRICS}
    m["fell"], m["length"] = np.zeros((len(labels), episodes), bool), np.full((len(labels), episodes), 100)
    for b, lab in enumerate(labels):
        f = final[names[lab["setting"]]]
        for k in ("return", "mean_speed_const", "smoothness"):
            m[k][b] = [f[k][lab["seed"]] if r else f[k][lab["seed"]] - 100 for r in read]
        for j in [e for e, r in enumerate(read) if r][: f["fell"][lab["seed"]]]:
            m["fell"][b, j] = True
    rows = results.episode_rows(m, m["length"], 0, np.zeros(len(labels), int),
                                "collect" if kind == "learning" else "planner", labels)
    dst.mkdir(parents=True)
    results.write_jsonl(dst / "metrics.jsonl", rows)
    obs = np.load(smoke_run[0] / "rollout_latest.npz")["obs"]
    if kind == "learning":
        plots.plot_sweep_curves(dst / "learning_curves.png", rows, names)
    sweep._mode_and_tg_figures(grid, dst, {i: obs[i % 2, -1] for i in range(len(names))})
    extra = {}
    if fig6b is not None:  # {n: MAE per seed}, as the sweep's open-loop figure returns it
        extra["fig6b"] = {str(n): {"mae_mean": round(float(np.mean(v)), 4), "mae_std": round(float(np.std(v)), 4),
                                   "mae_per_seed": v, "steps": 50} for n, v in fig6b.items()}
        plots.plot_open_loop(dst / "fig6b_open_loop.png", np.arange(50), obs[0, -1, :50, 0],
                             {f"n = {n}": obs[1, -1, :50, 0] for n in fig6b})
    sweep._write_outputs(grid, kind, sweep._final_rows(grid, rows, lambda r: r["episode"] >= 0 and read[r["episode"]]),
                         dst, 1.0, extra)
    return dst


def _zero_shot(dst, smoke_run, task, episode=-1):
    """`zero-shot --task TASK` over an episode of the smoke run's last rollout (2 seeds, 1 episode;
    seed 1's marked fallen), its ramp shortened to 0.3 s so that the constant part of the 0.6 s
    episode is not empty."""
    import jax.numpy as jnp

    from mjx_mbrl.learn.loop import Episode
    from mjx_mbrl.run.zeroshot import zero_shot

    d = {k: v[:, episode][:, None] for k, v in np.load(smoke_run[0] / "rollout_latest.npz").items() if v.ndim >= 2}
    ep = Episode(obs=jnp.asarray(d["obs"]), true_obs=jnp.asarray(d["true_obs"]), actions=jnp.asarray(d["actions"]),
                 length=jnp.asarray(d["length"]), fell=jnp.array([[False], [True]]), qpos=jnp.asarray(d["qpos"]),
                 command=jnp.asarray(d["actions"][..., :8]))
    cfg = Config.smoke().override([f"task.name={task}", "task.ramp_time=0.3"]).validate()
    source = lambda path, task, seeds, keys, overrides: (cfg, lambda: ep, None, "the smoke run's rollout", 2)
    zero_shot(smoke_run[0], task, episodes=1, seeds=2, out=dst, video=False, source=source)
    return [json.loads(line) for line in (dst / "metrics.jsonl").read_text().splitlines()]


def _baseline(dst, algo, evals):
    """A `baseline --algo ALGO` folder: evals[seed] = [(env steps, speed m/s, return)]."""
    from mjx_mbrl.baselines.brax_train import eval_row

    rows = [{"algo": algo, "seed": s, **eval_row(n, {
        "eval/episode_reward": ret, "eval/episode_task_return": ret, "eval/episode_speed_const": 50 * v,
        "eval/episode_const_steps": 50.0, "eval/episode_fell": 0.0, "eval/avg_episode_length": 100.0,
        "training/sps": 1000.0}), "wall_s": 1.0} for s, ev in evals.items() for n, v, ret in ev]
    dst.mkdir(parents=True)
    results.write_jsonl(dst / "metrics.jsonl", rows)


def _last(rows):
    return {s: max((r for r in rows if r["seed"] == s), key=lambda r: r["episode"]) for s in sorted({r["seed"] for r in rows})}


# seed -> speed after the ramp per episode, and the falls, of the made-up train runs
SPEEDS = {0: [0.0, 0.3, 0.5, 0.6], 1: [0.0, 0.2, 0.56, 0.7]}
RETURNS = {0: [-3.0, -2.0, -1.0, -0.5], 1: [-3.0, -1.5, -0.8, -0.4]}
NO_FALL = _grid_table({s: [False] * SMOKE_EPISODES for s in (0, 1)})


def _case_fig4(d, smoke_run):
    fell = {**NO_FALL, (1, 3): True}
    _train(d / "train", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS),
                                               **{"return": _grid_table(RETURNS)}, fell=fell))
    return {"speed_per_seed": [0.6, 0.7], "return_per_seed": [-0.5, -0.4], "falls": 1}


def _case_interleave(d, smoke_run):
    _train(d / "interleaved", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS)))
    _train(d / "explore_only", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(
        {0: [0.9, 0.1, 0.1, 0.1], 1: [0.9, 0.2, 0.2, 0.2]})))
    return {"interleaved_speed": pytest.approx((0.3 + 0.5 + 0.6 + 0.2 + 0.56 + 0.7) / 6),
            "explore_only_speed": pytest.approx(0.15)}


def _case_rough_sim(d, smoke_run):
    _train(d / "train", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS),
                                               fell={**NO_FALL, (0, 3): True, (1, 2): True}))
    return {"speed_per_seed": [0.6, 0.7], "falls": 1}  # seed 1 fell before its last episode


def _case_less_data(d, smoke_run):
    # seed 0 walks at its last episode; seed 1 is at speed but falls there (and at episode 2)
    _train(d / "train", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS),
                                               fell={**NO_FALL, (1, 2): True, (1, 3): True}))
    return {"walking_at_half": 0, "walking_at_last": 1, "seeds": 2, "falls": 2}  # 4 episodes: none at the 18th


def _case_pybullet(d, smoke_run):
    rows = [r for r in _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS), **{"return": _grid_table(RETURNS)},
                                   fell={**NO_FALL, (0, 1): True}) if r["seed"] == 0]  # one seed, as on PyBullet
    _train(d / "train", smoke_run, rows)
    return {"last_speed": 0.6, "last5_return": pytest.approx(-6.5 / 4), "falls_last5": 1}  # 4 episodes at smoke scale


def _case_fig7(d, smoke_run):
    # model-based: the mean over seeds reaches 0.55 m/s first at episode 3 (0.53 at 2)
    rows = _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS), fell=NO_FALL)
    _train(d / "train", smoke_run, rows)
    mb_steps = np.mean([r["env_steps"] for r in rows if r["episode"] == 3])
    _baseline(d / "ppo", "ppo", {0: [(0, 0.0, -5.0), (int(50 * mb_steps), 0.2, -2.0), (int(100 * mb_steps), 0.6, -1.0)],
                                 1: [(0, 0.0, -5.0), (int(300 * mb_steps), 0.6, -1.0)]})
    _baseline(d / "sac", "sac", {0: [(0, 0.1, -4.0), (int(10 * mb_steps), 0.55, -1.0)]})
    return {"ppo_ratio_speed": 200.0, "sac_ratio_speed": 10.0}  # PPO: the median of 100x and 300x


def _case_fig5_backward(d, smoke_run):
    _train(d / "train", smoke_run, smoke_run[1])
    rows = _zero_shot(d / "backward", smoke_run, "backward")
    assert len(rows) == 2
    return {"speed": pytest.approx(np.mean([r["mean_speed_const"] for r in rows]), abs=1e-4), "target": -0.3, "falls": 1}


def _case_fig5_turn(d, smoke_run):
    _train(d / "train", smoke_run, smoke_run[1])
    # each turn over another episode: the yaw rate is read off the episode, whatever the task
    got = {t: [r["mean_yaw_rate_const"] for r in _zero_shot(d / t, smoke_run, t, e)]
           for t, e in (("turn_left", -1), ("turn_right", -2))}
    assert got["turn_left"] != got["turn_right"]
    return got


def _learning(returns, speeds=(0.5, 0.5), smooth=(0.01, 0.01), fell=(0, 0)):
    return {"return": list(returns), "mean_speed_const": list(speeds), "smoothness": list(smooth), "fell": list(fell)}


def _case_fig6a(d, smoke_run):
    _sweep(d / "sweep", smoke_run, "fig6a",
           {"base": _learning((-0.3, -0.5)), "n=1": _learning((-0.6, -0.8)), "mode=sync": _learning((-1.5, -1.3)),
            "tg=False": _learning((-0.2, -0.4))})
    return {"return": {"base": pytest.approx(-0.4), "n=1": pytest.approx(-0.7), "mode=sync": pytest.approx(-1.4),
                       "tg=False": pytest.approx(-0.3)},
            "std": {k: pytest.approx(0.1) for k in ("base", "n=1", "mode=sync", "tg=False")}}


def _case_fig6b(d, smoke_run):
    _sweep(d / "sweep", smoke_run, "fig6b",
           {"n=1": _learning((-1.0, -1.0)), "n=2": _learning((-0.5, -0.5))}, fig6b={1: [0.3, 0.5], 2: [0.1, 0.2]})
    return {"mae": {"1": 0.4, "2": 0.15}, "std": {"1": 0.1, "2": 0.05}}


def _case_fig6c(d, smoke_run):
    _sweep(d / "sweep", smoke_run, "fig6c",
           {"base": _learning((-0.4, -0.6), speeds=(0.6, 0.7)), "mode=sync": _learning((-1.0, -1.2), speeds=(0.3, 0.4))})
    return {"async_speed": 0.65, "sync_speed": 0.35, "async_return": -0.5, "sync_return": -1.1}


def _case_fig6d(d, smoke_run):
    _sweep(d / "sweep", smoke_run, "fig6d",
           {"base": _learning((-0.4, -0.6), smooth=(0.01, 0.03), fell=(0, 1)),
            "tg=False": _learning((-0.3, -0.5), smooth=(0.05, 0.07), fell=(2, 1))})
    return {"smoothness_tg": 0.02, "smoothness_no_tg": 0.06, "falls_tg": 1, "falls_no_tg": 3,
            "return_tg": -0.5, "return_no_tg": -0.4}


def _case_table1(d, smoke_run):
    _train(d / "train", smoke_run, smoke_run[1])
    # smoke's planner: 2 iterations, gamma 0.5, horizon 24 steps (144 ms); iterations=2 is the base;
    # horizon in ms (6 ms steps): 16 -> 96, 32 -> 192
    p = lambda *r: _learning(r)
    _sweep(d / "sweep", smoke_run, "table1",
           {"base": p(-0.4, -0.6), "iterations=1": p(-1.0, -2.0), "gamma=0.0": p(-0.8, -0.8), "gamma=0.9": p(-1.2, -1.6),
            "horizon=16": p(-2.0, -3.0), "horizon=32": p(-0.7, -0.9)})
    return {"iterations_return": {"2": -0.5, "1": -1.5}, "iterations_std": {"2": 0.1, "1": 0.5},
            "gamma_return": {"0.5": -0.5, "0.0": -0.8, "0.9": -1.4}, "gamma_std": {"0.5": 0.1, "0.0": 0.0, "0.9": 0.2},
            "horizon_return": {"144": -0.5, "96": -2.5, "192": -0.8}, "horizon_std": {"144": 0.1, "96": 0.5, "192": 0.1}}


def _case_transfer(d, smoke_run):
    """The MJX prior (the smoke run), five zero-shot drives kept by `reproduce` from what `drive`
    prints, five adapted runs of 9 PyBullet episodes (rows as the host robot's job writes them: 3
    rounds of 3 MPC episodes) and PyBullet from scratch (4 episodes, last return -0.5). Seeds 0 and 4
    meet the goal (seed 4's 9th return equals scratch's last); seed 1 is at 0.54 m/s at the 6th
    episode alone, seed 2 falls at the 2nd, seed 3's 9th return is below scratch's (its 8th above)."""
    from mjx_mbrl.cli.main import _dumps
    from mjx_mbrl.core.metrics import METRICS

    _train(d / "mjx", smoke_run, _smoke_rows(smoke_run, mean_speed_const=_grid_table(SPEEDS)))
    for k, (v, ret, fell) in enumerate(((0.5, -1.2, False), (0.4, -1.4, True), (0.45, -1.0, False),
                                        (0.3, -2.0, True), (0.6, -0.9, False))):
        record = {"clock": "virtual", "wall_s": 1.5, "return": ret, "mean_speed_const": v, "fell": fell,
                  "latency_steps_used": [4], "steps": 100, "plans": 9, "late_entries": 0, "steps_without_plan": 0,
                  "overruns": 0, "plan_ms_median": None, "plan_ms_p95": None, "plan_ms_max": None}
        argv = ["drive", "--robot", "pybullet", "--virtual", "--run", str(k)]
        assert reproduce.run_one(spec.Run(f"zeroshot_{k}", "drive"), argv, d,
                                 lambda a: print("pybullet build time: ...") or print(_dumps(record)) or 0) == 0
    speed = {k: [0.4, 0.5, 0.5, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6] for k in range(5)}
    speed[1] = [0.4, 0.5, 0.5, 0.6, 0.6, 0.54, 0.6, 0.6, 0.6]
    ret = {k: [-1.5] * 8 + [-0.4] for k in range(5)}
    ret[3], ret[4] = [-1.5] * 7 + [-0.3, -0.6], [-1.5] * 8 + [-0.5]
    for k in range(5):
        m = {key: np.zeros((1, 9)) for key in METRICS}
        m["mean_speed_const"][0], m["return"][0] = speed[k], ret[k]
        m["fell"], m["length"] = np.array([[k == 2 and e == 1 for e in range(9)]]), np.full((1, 9), 100)
        rows = [r for first in (0, 3, 6) for r in results.episode_rows(
            {key: x[:, first:first + 3] for key, x in m.items()}, m["length"][:, first:first + 3], first,
            np.array([100 * first]), "mpc")]
        (d / f"adapt_{k}").mkdir(parents=True)
        results.write_jsonl(d / f"adapt_{k}" / "metrics.jsonl", rows[::-1])  # read in episode order
    _train(d / "scratch", smoke_run, [r for r in _smoke_rows(
        smoke_run, mean_speed_const=_grid_table(SPEEDS), **{"return": _grid_table(RETURNS)},
        fell={**NO_FALL, (0, 1): True}) if r["seed"] == 0])
    return {"goal_met": 2, "met": [True, False, False, False, True], "speed": list(speed.values()),
            "return": list(ret.values()), "falls": [0, 0, 1, 0, 0],
            "zero_shot": {"speed": [0.5, 0.4, 0.45, 0.3, 0.6], "return": [-1.2, -1.4, -1.0, -2.0, -0.9], "falls": 2},
            "scratch": {"episodes": 4, "last_speed": 0.6, "last_return": -0.5, "falls": 1}, "mjx_speed": [0.6, 0.7]}


CASES = {n[len("_case_"):]: f for n, f in list(globals().items()) if n.startswith("_case_")}


def _approx(v):
    if isinstance(v, dict):
        return {k: _approx(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_approx(x) for x in v]
    return pytest.approx(v, abs=1e-5) if isinstance(v, float) else v


@pytest.mark.parametrize("name", experiments.MODULES)
def test_every_claim_summarises_and_draws_its_smoke_runs(name, smoke_run, tmp_path):
    """A claim's summary of run folders laid out as `reproduce NAME --scale smoke` leaves them is
    the known answer of their rows, its status and table cell are computed from it, and its figure
    is a PNG. A claim added to the registry without a case here fails."""
    claim = experiments.get(name)
    assert "smoke" in claim.runs and claim.summarize is not None, f"{name}: no smoke runs or no summarize"
    assert name in CASES, f"no smoke case for the claim {name}: add _case_{name}"
    out = tmp_path / name
    expected = CASES[name](out, smoke_run)
    assert {r.folder for r in claim.runs["smoke"]} <= {p.name for p in out.iterdir()}, "a run's folder is missing"
    m = claim.measure(out, "smoke", "cpu", "2000-01-01", claim.seeds["smoke"], "mjx-mbrl reproduce")
    assert m["values"] == _approx(expected)
    assert m["status"] in spec.STATUSES and isinstance(claim.ours(m["values"]), str)
    json.loads(json.dumps(m))  # a summary is JSON
    if claim.figure is not None:
        assert len(m["files"]) == 1, f"{name}: figure() found no figure"
        assert Path(m["files"][0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
