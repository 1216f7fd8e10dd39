"""Ablation sweeps (paper Table 1 and Fig. 6): a grid of settings x K seeds as one vmapped, jitted
computation per phase, its batch axis sharded over the local devices.

Sweepable fields: run/fields.py (`FIELDS`, the one table).
Each setting is a traced `loop.Knobs`; values that change array shapes (horizon, iterations, n,
obs_delay)
run padded to the grid's largest and masked, so one compile serves the whole grid (`pad=False`
instead compiles once per distinct shape, to measure what padding costs).

Kinds:
  planner   one trained model (a `train` checkpoint); `episodes` evaluation episodes per setting and
            seed, seed k planning through training seed k mod N's model (Table 1)
  learning  the whole learning run per setting and seed (Fig. 6a)
Every setting uses the same keys per seed (common random numbers), so a setting's runs equal the
same runs done one at a time, and on any number of devices, to float rounding. The closed loop
amplifies rounding (contacts, elite selection), and XLA's kernels round differently at other batch
widths and thread counts, so bit-for-bit equal episodes need equal widths per device (tests/
test_sweep.py shows how); seed-to-seed spread dwarfs the difference.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.core import devices, streams
from mjx_mbrl.learn import loop
from mjx_mbrl.model import buffer, network
from mjx_mbrl.sim.robot import Robot
from mjx_mbrl.io import results
from mjx_mbrl.run import host, runner
from mjx_mbrl.run.fields import ALIAS_OF, ALIASES, BY_NAME, FIELDS, LEARNING_ONLY, SHAPED, SWEEPABLE  # noqa: F401
from mjx_mbrl.core.devices import Batch
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.core.metrics import episode_metrics_fn
from mjx_mbrl.io import plots

KINDS = ("planner", "learning")
METRICS = ("return", "mean_speed_const", "tracking_error", "smoothness")
# the paper's Table 1 (return, 5 episodes), horizon in control steps of 6 ms (150 ms = 25 steps)
PAPER_TABLE1 = {"cem.iterations": {1: -1.83, 3: -0.95, 5: -0.44, 10: -0.43},
                "cem.gamma": {0.0: -1.38, 0.3: -0.80, 0.5: -0.44, 0.9: -1.65},
                "cem.horizon": {25: -2.44, 50: -0.40, 75: -0.44, 100: -0.68}}


def field_value(cfg: Config, name: str):
    section, field = name.split(".")
    return getattr(getattr(cfg, section), field)


@dataclass(frozen=True)
class Grid:
    """The settings of a sweep: each a validated Config differing from `base` in `fields` only."""

    base: Config
    fields: tuple[str, ...]  # the swept config fields, in the order given
    settings: tuple[Config, ...]
    each: bool  # one field at a time (the others at base) rather than the product

    def label(self, i: int) -> dict:
        return {f: field_value(self.settings[i], f) for f in self.fields}

    def name(self, i: int) -> str:
        diff = [f"{ALIAS_OF[f]}={field_value(self.settings[i], f)}" for f in self.fields
                if field_value(self.settings[i], f) != field_value(self.base, f)]
        return ", ".join(diff) or "base"


def parse_grid(base: Config, specs: list[str], kind: str, each: bool = False) -> Grid:
    """specs: ["field=v1,v2", ...] with fields by alias or config name. The product of the values,
    or with `each` the base setting plus each field's values one at a time."""
    if kind not in KINDS:
        raise ConfigError(f"--kind: unknown {kind!r}; known: {', '.join(KINDS)}")
    if not specs:
        raise ConfigError("--grid: give at least one FIELD=V1,V2,... (fields: " + ", ".join(ALIASES) + ")")
    fields, values = [], []
    for spec in specs:
        name, sep, vals = spec.partition("=")
        field = ALIASES.get(name, name)
        if not sep or not vals.strip(","):
            raise ConfigError(f"--grid expects FIELD=V1,V2,..., got {spec!r}")
        if field not in SWEEPABLE:
            raise ConfigError(f"--grid: {name!r} is not sweepable; sweepable: "
                              + ", ".join(f"{a} ({f})" for a, f in ALIASES.items()))
        if field in fields:
            raise ConfigError(f"--grid: {name!r} given twice")
        if kind == "planner" and field in LEARNING_ONLY:
            raise ConfigError(f"--grid: {name!r} changes how the model is trained; sweep it with --kind learning")
        fields.append(field)
        values.append([v for v in vals.split(",") if v])

    def setting(assign: list[tuple[str, str]]) -> Config:
        try:
            return base.override([f"{f}={v}" for f, v in assign]).validate()
        except ConfigError as e:
            raise ConfigError(f"--grid setting {', '.join(f'{f}={v}' for f, v in assign)}: {e}") from None

    for f, vs, spec in zip(fields, values, specs):
        seen = {}
        for v in vs:
            value = field_value(setting([(f, v)]), f)
            if value in seen:
                raise ConfigError(f"--grid {spec}: {v} is {seen[value]} again (each value once)" if v != seen[value]
                                  else f"--grid {spec}: {v} given twice (each value once)")
            seen[value] = v
    if each:
        settings = [base]
        for f, vs in zip(fields, values):
            settings += [setting([(f, v)]) for v in vs]
    else:
        settings = [setting(list(zip(fields, combo))) for combo in itertools.product(*values)]
    unique = []
    for s in settings:
        if s not in unique:
            unique.append(s)
    return Grid(base, tuple(fields), tuple(unique), each)


def groups(grid: Grid, pad: bool = True) -> list[tuple[Config, list[int]]]:
    """(static config, setting indices) per compiled graph: one padded to the grid's largest shapes,
    or (pad=False) one per distinct (horizon, iterations, n)."""
    rough = any(s.sim.enabled for s in grid.settings)  # then every setting runs the rough path

    def sized(cfg: Config, shape) -> Config:
        return cfg.override([f"{f}={v}" for f, v in zip(SHAPED, shape)] + (["sim.rough=true"] if rough else []))

    shape = lambda s: tuple(field_value(s, f) for f in SHAPED)
    if pad:
        top = tuple(max(field_value(s, f) for s in grid.settings) for f in SHAPED)
        return [(sized(grid.base, top), list(range(len(grid.settings))))]
    out: dict[tuple, list[int]] = {}
    for i, s in enumerate(grid.settings):
        out.setdefault(shape(s), []).append(i)
    return [(sized(grid.base, k), v) for k, v in out.items()]


def _stack(trees):
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def _batch(grid: Grid, idx: list[int], seeds: int, seed0: int):
    """Knobs, keys and labels of settings idx x seeds (setting-major)."""
    knobs = _stack([loop.knobs(grid.settings[i]) for i in idx for _ in range(seeds)])
    keys = jnp.tile(runner.seed_keys(seed0, seeds), (len(idx), 1))
    labels = [{"setting": i, **grid.label(i), "seed": s} for i in idx for s in range(seeds)]
    return knobs, keys, labels


# -- learning sweeps ---------------------------------------------------------------------------------


def learning(grid: Grid, seeds: int, opts: host.Options, pad: bool = True) -> dict:
    """The whole learning run for every setting x seed, one host-loop job per compiled group
    (out/runs/group<g>: checkpoints every phase, resumable), then the sweep's tables and figures."""
    out = Path(opts.out)
    with host.claim(out, "learning-sweep", opts.resume):
        t0 = time.perf_counter()
        rows, finals = [], {}
        for g, (static, idx) in enumerate(groups(grid, pad)):
            knobs, keys, labels = _batch(grid, idx, seeds, opts.seed)
            job = runner.LearnJob(static, keys, knobs, labels, desc=f"group {g}: ")
            at = out / "runs" / f"group{g}"  # a resumed sweep starts its groups not begun yet
            gopts = dataclasses.replace(opts.at(at), resume=opts.resume and host.held(at, detail=False) is not None)
            res = runner.learn(job, gopts)
            rows += res.rows
            best = devices.host(res.state.train.best)  # the figures below run in each process on its own copy
            for b, lab in enumerate(labels):
                finals[(lab["setting"], lab["seed"])] = (job.runner, jax.tree.map(lambda x: x[b], best), b, g)
        wall = time.perf_counter() - t0
        results.write_jsonl(out / "metrics.jsonl", rows)
        devices.barrier("sweep outputs")  # process 0's files (rollouts) are all written
        last = grid.base.loop.episodes_per_round
        final = _final_rows(grid, rows, lambda r: r["episode"] >= grid.base.loop.total_episodes - last)
        extra = _learning_figures(grid, seeds, out, rows, finals, opts.seed)
        return _write_outputs(grid, "learning", final, out, wall, extra)


def _learning_figures(grid: Grid, seeds: int, out: Path, rows, finals, seed0) -> dict:
    plots.plot_sweep_curves(out / "learning_curves.png", rows, [grid.name(i) for i in range(len(grid.settings))])
    rollouts = {}
    for (i, s), (_, _, b, g) in finals.items():
        if s == 0:
            rollouts[i] = np.load(out / "runs" / f"group{g}" / "rollout_latest.npz")["obs"][b, -1]
    extra = {}
    _mode_and_tg_figures(grid, out, rollouts)
    if "model.multi_step" in grid.fields:
        extra["fig6b"] = _open_loop_figure(grid, seeds, out, finals, seed0)
    return extra


def _one_factor(grid: Grid, field: str) -> list[int]:
    """Settings that differ from the base in `field` only (the base included), by value."""
    idx = [i for i, s in enumerate(grid.settings)
           if all(field_value(s, f) == field_value(grid.base, f) for f in grid.fields if f != field)]
    return sorted(idx, key=lambda i: _sort_key(field_value(grid.settings[i], field)))


def _mode_and_tg_figures(grid: Grid, out: Path, rollouts: dict) -> None:
    """Fig. 6c (speed tracking by MPC mode) and Fig. 6d (front-left swing, TG vs no TG) from seed
    0's last episode of each setting, where the grid varies those fields."""
    cfg = grid.base
    if "mpc.mode" in grid.fields:
        idx = _one_factor(grid, "mpc.mode")
        plots.plot_speed_profiles(out / "fig6c_speed_tracking.png", cfg,
                                  {f"mode={field_value(grid.settings[i], 'mpc.mode')}": rollouts[i] for i in idx})
    if "tg.enabled" in grid.fields:
        idx = _one_factor(grid, "tg.enabled")
        plots.plot_swing(out / "fig6d_swing.png", cfg,
                         {("with TG" if field_value(grid.settings[i], "tg.enabled") else "without TG"): rollouts[i]
                          for i in idx})


def _open_loop_figure(grid: Grid, seeds: int, out: Path, finals, seed0: int, steps: int = 150) -> dict:
    """Fig. 6b: each n's final models predict forward velocity open loop along a trajectory none of
    them trained on (a fresh MPC episode planned through the grid's first setting's seed-0 model:
    the base with --each), from the end of the speed ramp. Returns {n: velocity MAE over seeds}."""
    cfg = grid.base
    run0, params0, _, _ = finals[(0, 0)]
    key = streams.stream(seed0, streams.OPEN_LOOP)
    eps, _ = jax.jit(lambda p, k: loop.model_episodes(run0.robot, run0.model, run0.cfg, p, k[None],
                                                      loop.knobs(grid.settings[0])))(params0, key)
    obs, acts = np.asarray(eps.obs[0]), np.asarray(buffer.pair_actions(eps.actions[0], cfg.model.obs_delay))
    length = int(eps.length[0])
    t0 = min(int(round(cfg.task.ramp_time / cfg.robot.control_dt)), length // 2)
    t0 = max(t0, cfg.robot.history - 1)
    steps = min(steps, length - t0)
    H = cfg.robot.history
    hist0 = jnp.asarray(obs[t0 - H + 1: t0 + 1])
    true = obs[t0 + 1: t0 + 1 + steps, 0]
    errors, preds = {}, {}
    for i in _one_factor(grid, "model.multi_step"):
        n = field_value(grid.settings[i], "model.multi_step")
        errors[n] = []
        for s in range(seeds):
            run, mp, _, _ = finals[(i, s)]
            pred = np.asarray(network.open_loop(run.model, mp, hist0, jnp.asarray(acts[t0: t0 + steps])))[:, 0]
            errors[n].append(float(np.mean(np.abs(pred - true))))
            if s == 0:
                preds[f"n = {n} (MAE {errors[n][0]:.3f} m/s)"] = pred
    t = cfg.robot.control_dt * np.arange(t0 + 1, t0 + 1 + steps)
    plots.plot_open_loop(out / "fig6b_open_loop.png", t, true, preds,
                         title=f"Open-loop prediction over {steps} steps of an unseen trajectory (seed 0 models)")
    return {str(n): {"mae_mean": round(float(np.mean(v)), 4), "mae_std": round(float(np.std(v)), 4),
                     "mae_per_seed": [round(x, 4) for x in v], "steps": steps} for n, v in errors.items()}


# -- planner sweeps ----------------------------------------------------------------------------------


class PlannerJob(host.Job):
    """A planner sweep's evaluation: one step per (group, episode), every setting x seed of the group
    planning one episode through the trained model (seed k through training seed k mod N's)."""

    kind, unit, x_axis = "planner-sweep", "episode batch", "episode"

    def __init__(self, grid: Grid, checkpoint_path, seeds: int, episodes: int, opts: host.Options, pad: bool):
        """opts: the run's folder (out) and key stream (seed)."""
        seed0 = opts.seed
        self.grid, self.seeds, self.out, self.seed0 = grid, seeds, Path(opts.out), seed0
        _, self.rs, meta = runner.load_run(checkpoint_path)
        self.n_train, self.model_step = meta.runs, meta.done  # the newest intact step's model
        self.groups = groups(grid, pad)
        self.cfg = grid.base
        self.todo = [(g, e) for g in range(len(self.groups)) for e in range(episodes)]
        self.steps = [f"group {g} episode {e}" for g, e in self.todo]
        self.labels = [lab for _, idx in self.groups for lab in _batch(grid, idx, seeds, seed0)[2]]
        self.ident = {"checkpoint": str(Path(checkpoint_path).resolve()), "seeds": seeds, "episodes": episodes,
                      "settings": [grid.label(i) for i in range(len(grid.settings))], "seed0": seed0, "pad": pad}
        self.prepared = {}  # per group, built once: its batch and compiled functions
        self.base_key = streams.stream(seed0, streams.PLANNER_SWEEP)

    def init(self):
        return {"wall_s": np.float32(0.0)}

    def template(self, done, meta):
        return {"wall_s": jax.ShapeDtypeStruct((), np.float32)}

    def _prepared(self, g: int):
        if g not in self.prepared:
            static, idx = self.groups[g]
            knobs, _, labels = _batch(self.grid, idx, self.seeds, self.seed0)
            seed_of = jnp.array([lab["seed"] for lab in labels])
            params = jax.tree.map(lambda x: x[seed_of % self.n_train], self.rs.train.best)
            robot = Robot(static.robot, static.tg, static.sim, static.state_frames, len(labels))
            model = network.build(static)
            episodes_fn = Batch(len(labels)).jit(lambda p, n, k: jax.tree.map(
                lambda x: x[0], loop.model_episodes(robot, model, static, p, k[None], n)[0]))
            self.prepared[g] = (knobs, labels, seed_of, params, episodes_fn, episode_metrics_fn(static))
        return self.prepared[g]

    def step(self, i, state, emit):
        g, e = self.todo[i]
        knobs, labels, seed_of, params, episodes_fn, metrics_fn = self._prepared(g)
        keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.fold_in(self.base_key, s), e))(seed_of)
        t0 = time.perf_counter()
        eps = episodes_fn(params, knobs, keys)
        m = metrics_fn(jax.tree.map(lambda x: x[:, None], eps))
        jax.block_until_ready(m)
        wall = float(state["wall_s"]) + time.perf_counter() - t0
        rows = results.episode_rows(m, np.asarray(eps.length)[:, None], e, np.zeros(len(labels), int), "planner",
                                    labels)
        files = ()
        if e == 0:  # runs in order (setting, seed) of the group's settings
            files = (functools.partial(results.save_rollout, self.out, jax.tree.map(lambda x: x[:, None], eps), 0,
                                       self.groups[g][0].robot, f"rollout_group{g}.npz"),)
        return host.StepResult({"wall_s": np.float32(wall)}, rows, "", files)

    def finish(self, res: host.Result, opts: host.Options) -> dict:
        grid, out = self.grid, self.out
        devices.barrier("sweep outputs")  # process 0's files (rollouts) are all written
        final = _final_rows(grid, res.rows, lambda r: True)
        rollouts = {}
        for g, (_, idx) in enumerate(self.groups):
            data = np.load(out / f"rollout_group{g}.npz")
            for j, i in enumerate(idx):
                rollouts[i] = data["true_obs"][j * self.seeds, 0]
        _mode_and_tg_figures(grid, out, rollouts)
        return _write_outputs(grid, "planner", final, out, float(res.state["wall_s"]), {"checkpoint_step": self.model_step})


def planner(grid: Grid, checkpoint_path, seeds: int, episodes: int, opts: host.Options, pad: bool = True) -> dict:
    """`episodes` evaluation episodes per setting and seed through a trained model, a checkpoint
    after every episode batch (then opts.on_saved(batches done)); resumable."""
    job = PlannerJob(grid, checkpoint_path, seeds, episodes, opts, pad)
    return host.run(job, opts).output


# -- outputs ---------------------------------------------------------------------------------------


def _final_rows(grid: Grid, rows: list[dict], use) -> list[dict]:
    """One row per setting and seed: the metrics' mean over the episodes `use` selects (planner: the
    evaluation episodes; learning: the last round), and the falls among them."""
    out = []
    for i in range(len(grid.settings)):
        for s in sorted({r["seed"] for r in rows if r["setting"] == i}):
            sel = [r for r in rows if r["setting"] == i and r["seed"] == s and use(r)]
            out.append({"setting": i, "name": grid.name(i), **grid.label(i), "seed": s, "episodes": len(sel),
                        **{k: round(float(np.mean([r[k] for r in sel])), 5) for k in METRICS},
                        "falls": sum(r["fell"] for r in sel)})
    return out


def _summary(grid: Grid, final: list[dict]) -> list[dict]:
    out = []
    for i in range(len(grid.settings)):
        sel = [r for r in final if r["setting"] == i]
        row = {"setting": i, "name": grid.name(i), **grid.label(i), "seeds": len(sel)}
        for k in METRICS:
            v = [r[k] for r in sel]
            row[f"{k}_mean"], row[f"{k}_std"] = round(float(np.mean(v)), 5), round(float(np.std(v)), 5)
        row["falls"] = sum(r["falls"] for r in sel)
        out.append(row)
    return out


def table_markdown(grid: Grid, summary: list[dict], kind: str) -> str:
    """One table per swept field in the paper's Table 1 layout (values across, return below, the
    paper's return where it has one); a product grid gets one row per setting instead."""
    by = {r["setting"]: r for r in summary}
    dt_ms = 1e3 * grid.base.robot.control_dt
    fmt = lambda f, v: f"{v * dt_ms:g}" if f == "cem.horizon" else str(v)
    cell = lambda r: f"{r['return_mean']:.2f} ± {r['return_std']:.2f}" + (f" ({r['falls']} falls)" if r["falls"] else "")
    what = "evaluation episodes" if kind == "planner" else "last-round episodes"
    lines = [f"Return (sum of r dt per episode), mean ± std over {summary[0]['seeds']} seeds of the "
             f"mean over each seed's {what}; falls among those episodes; smoothness: mean squared change "
             f"of the commanded motor angles per control step; bold: the base setting.", ""]
    if grid.each or len(grid.fields) == 1:
        for f in grid.fields:
            idx = _one_factor(grid, f)
            vals = [field_value(grid.settings[i], f) for i in idx]
            head = [f"**{fmt(f, v)}**" if v == field_value(grid.base, f) else fmt(f, v) for v in vals]
            lines += [f"| {_title(f)} | " + " | ".join(head) + " |", "|---|" + "---:|" * len(vals),
                      "| return | " + " | ".join(cell(by[i]) for i in idx) + " |",
                      "| mean speed after the ramp (m/s) | " + " | ".join(f"{by[i]['mean_speed_const_mean']:.3f}" for i in idx) + " |",
                      "| smoothness (rad^2 per step) | " + " | ".join(f"{by[i]['smoothness_mean']:.4f}" for i in idx) + " |"]
            if f in PAPER_TABLE1:
                lines.append("| paper | " + " | ".join(
                    f"{PAPER_TABLE1[f][v]:.2f}" if v in PAPER_TABLE1[f] else "" for v in vals) + " |")
            lines.append("")
    else:
        lines += ["| " + " | ".join(_title(f) for f in grid.fields) + " | return | mean speed after the ramp (m/s) |",
                  "|" + "---|" * len(grid.fields) + "---:|---:|"]
        for i in range(len(grid.settings)):
            lines.append("| " + " | ".join(fmt(f, field_value(grid.settings[i], f)) for f in grid.fields)
                         + f" | {cell(by[i])} | {by[i]['mean_speed_const_mean']:.3f} |")
    return "\n".join(lines) + "\n"


def _sort_key(v):
    return (1, str(v)) if isinstance(v, (str, bool)) else (0, float(v))


def _title(field: str) -> str:
    return BY_NAME[field].title


def _write_outputs(grid: Grid, kind: str, final: list[dict], out: Path, wall: float, extra: dict) -> dict:
    summary = _summary(grid, final)
    results.write_csv(out / "results.csv", final)
    results.write_csv(out / "summary.csv", summary)
    results.write_text(out / "table.md", table_markdown(grid, summary, kind))
    files = sorted(p.name for p in out.iterdir() if p.suffix in (".csv", ".md", ".png"))
    result = {"kind": kind, "settings": len(grid.settings), "wall_s": round(wall, 1), "summary": summary,
              **extra, "files": files}
    results.write_json(out / "summary.json", result)
    return result
