"""Speed measurements (never asserted in tests): MJX physics steps/s and compile time vs batch size."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import shutil
import statistics
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import Config
from mjx_mbrl.core.rollout import rollout
from mjx_mbrl.io import checkpoint, results
from mjx_mbrl.learn import loop
from mjx_mbrl.model import buffer as B
from mjx_mbrl.model import network, training
from mjx_mbrl.plan import cem, controllers
from mjx_mbrl.run import host
from mjx_mbrl.run.runner import LearnJob, Runner, seed_keys, seed_knobs
from mjx_mbrl.sim import tg
from mjx_mbrl.sim.robot import Robot


def bench_step(cfg: Config, envs: int, steps: int, repeats: int = 3) -> dict:
    """Time `steps` control steps of `envs` vmapped robots under the nominal TG action."""
    robot = Robot(cfg.robot, cfg.tg, cfg.sim, worlds=envs)
    keys = jax.random.split(jax.random.PRNGKey(0), envs)
    actions = jnp.tile(tg.nominal_action(cfg.tg), (steps, envs, 1))
    step = jax.vmap(robot.step)
    run = jax.jit(lambda s, a: rollout(step, s, a, lambda s, a: s.done)[0].data.qpos)
    state = jax.jit(jax.vmap(lambda k: robot.reset(k, True)))(keys)
    t0 = time.perf_counter()
    compiled = run.lower(state, actions).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(state, actions))  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(state, actions))
        times.append(time.perf_counter() - t0)
    best = min(times)
    physics = envs * steps * robot.substeps
    return {
        "bench": "step", "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
        "impl": robot.impl, "envs": envs, "control_steps": steps, "substeps": robot.substeps, "compile_s": round(compile_s, 2),
        "run_s": round(best, 4), "physics_steps_per_s": round(physics / best),
        "control_steps_per_s": round(envs * steps / best),
    }


def print_table(rows: list[dict], as_json: bool) -> None:
    if as_json:
        for r in rows:
            print(json.dumps(r))
        return
    print(f"{'impl':>5} {'envs':>7} {'compile s':>10} {'run s':>9} {'physics steps/s':>16} {'control steps/s':>16}")
    for r in rows:
        print(f"{r['impl']:>5} {r['envs']:>7} {r['compile_s']:>10.2f} {r['run_s']:>9.4f} "
              f"{r['physics_steps_per_s']:>16,} {r['control_steps_per_s']:>16,}")
    if rows:
        print(f"device: {rows[0]['device']} ({rows[0]['platform']}), {rows[0]['substeps']} physics steps "
              f"per control step")


def bench_train(cfg: Config, variants: list[dict], seeds: int = 1, repeats: int = 3, trace=None) -> list[dict]:
    """Multi-step-loss training throughput: training phases of epochs x steps_per_epoch Adam updates
    (the normaliser fit and each epoch's validation pass included) on n-step windows drawn from a
    buffer of random data the size of the paper protocol (36 episodes of 1250 steps), `seeds`
    models vmapped (each with its own buffer), as the learning loop trains them. `variants`: dicts
    of model config fields (e.g. multi_step, batch_size, train_dtype, loss_unroll, epochs,
    steps_per_epoch), each compiled first, then timed in interleaved rounds (best of `repeats`).
    `trace`: a folder for one jax.profiler trace of the first variant's phase."""
    key = jax.random.PRNGKey(0)
    steps = cfg.episode_steps
    one = B.Buffer(obs=jax.random.normal(key, (36, steps + 1, O.DIM)), actions=jax.random.normal(key, (36, steps, 12)),
                   length=jnp.full((36,), steps, jnp.int32), count=jnp.array(36, jnp.int32))
    buf = jax.tree.map(lambda x: jnp.array(jnp.broadcast_to(x, (seeds,) + x.shape)), one)
    keys = jax.random.split(key, seeds)
    runs = []
    for v in variants:
        mcfg = dataclasses.replace(cfg.model, **v)
        model = network.Dynamics.from_config(network.MinitaurSpec.from_config(cfg), mcfg)
        state = jax.vmap(lambda k: training.init_train_state(model, mcfg, k))(keys)
        fn = jax.jit(jax.vmap(lambda s, b, k, model=model, mcfg=mcfg:
                              training.train(model, mcfg, s, b, k, training.Phase(mcfg.multi_step))[0].params.net))
        t0 = time.perf_counter()
        compiled = fn.lower(state, buf, keys).compile()
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(compiled(state, buf, keys))  # warm-up
        runs.append((v, mcfg, compiled, state, compile_s, []))
    if trace is not None:
        _, _, compiled, state, _, _ = runs[0]
        with jax.profiler.trace(str(trace)):
            jax.block_until_ready(compiled(state, buf, keys))
    for r in range(repeats):
        ks = jax.vmap(lambda k: jax.random.fold_in(k, r + 1))(keys)
        for _, _, compiled, state, _, times in runs:
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(state, buf, ks))
            times.append(time.perf_counter() - t0)
    rows = []
    for v, mcfg, _, _, compile_s, times in runs:
        best = min(times)
        n = mcfg.epochs * mcfg.steps_per_epoch
        rows.append({"bench": "train", "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
                     "seeds": seeds, "multi_step": mcfg.multi_step, "batch": mcfg.batch_size, "hidden": list(mcfg.hidden),
                     "train_dtype": mcfg.train_dtype, "loss_unroll": mcfg.loss_unroll,
                     "loss_rollout": mcfg.loss_rollout, "epochs": mcfg.epochs,
                     "updates": n, "compile_s": round(compile_s, 2), "run_s": round(best, 4),
                     "windows_per_s": round(seeds * n * mcfg.batch_size / best),
                     "updates_per_s": round(n / best, 1)})
    return rows


def bench_plan(cfg: Config, seeds: int, repeats: int = 30, chain: bool = True) -> dict:
    """Wall time of one CEM plan through the learned model (random weights; the arithmetic does
    not depend on their values), `seeds` plans vmapped; median over `repeats` after warm-up; and
    (chain) beside it, in the same process, the plan's MLP chain alone."""
    model = network.build(cfg)
    mp = model.init(jax.random.PRNGKey(0))
    robot_low, robot_high = tg.action_bounds(cfg.robot)
    ctrl = controllers.model_controller(cfg, model, mp, robot_low, robot_high)
    start = controllers.ModelState(jnp.zeros((cfg.robot.history, O.DIM)), jnp.zeros((), jnp.int32))
    mean = jnp.tile(tg.nominal_action(cfg.tg), (cfg.cem.horizon, 1))

    plan_knobs = cem.knobs(cfg.cem)

    def one(key):
        return ctrl.planner.plan(ctrl.planner.init(mean, key), start, plan_knobs)[1].mean

    c = cfg.cem

    def mlp_chain(key):
        """The plan's MLP alone: iterations x horizon dependent steps of the model's network on a
        (population, inputs) batch, each output fed back into the inputs (the floor a plan's
        rollout cannot go under; the goal is a plan within 1.25x of it)."""
        x = jax.random.normal(key, (c.population, model.in_dim))
        body = lambda x, _: (x.at[:, : model.spec.delta_dim].add(1e-3 * model.apply_net(mp.net, x)), None)
        return jax.lax.scan(body, x, None, length=c.iterations * c.horizon)[0]

    keys = jax.random.split(jax.random.PRNGKey(1), seeds) if seeds > 1 else jax.random.PRNGKey(1)

    def timed(f):  # -> (compile s, median s, min s)
        fn = jax.jit(jax.vmap(f)) if seeds > 1 else jax.jit(f)
        t0 = time.perf_counter()
        compiled = fn.lower(keys).compile()
        compile_s = time.perf_counter() - t0
        for _ in range(3):
            jax.block_until_ready(compiled(keys))
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(keys))
            times.append(time.perf_counter() - t0)
        return compile_s, statistics.median(times), min(times)

    compile_s, med, fastest = timed(one)
    chain_med = timed(mlp_chain)[1] if chain else float("nan")
    dt = cfg.robot.control_dt
    return {"bench": "plan", "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
            "seeds": seeds, "iterations": c.iterations, "population": c.population, "horizon": c.horizon,
            "unroll": c.unroll, "rollout": c.rollout, "fused_dtype": c.fused_dtype, "fused_block": c.fused_block,
            "hidden": list(cfg.model.hidden), "compile_s": round(compile_s, 2), "median_ms": round(1e3 * med, 3),
            "min_ms": round(1e3 * fastest, 3), "chain_ms": round(1e3 * chain_med, 3),
            "plan_over_chain": round(med / chain_med, 2), "latency_steps": int(-(-med // dt)),
            "control_dt_ms": round(1e3 * dt, 3)}


def bench_checkpoint(cfg: Config, seeds: int, directory, repeats: int = 3, step_s: float = 1.0) -> dict:
    """Cost of the checkpoint checksums on a run state of the preset's sizes (`seeds` runs; random
    values): save and restore wall time (best of `repeats`), and within them the SHA-256 of every
    array, which each save computes once and each restore once more. Then the host loop's I/O on
    the critical path: 1 + `repeats` steps of `step_s` seconds each (the host waiting, as on a
    device) over that state, each adding loop.episodes_per_round new episodes to the buffer and
    checkpointed as `train` does (the buffer slice by slice: only the new episodes are written),
    the new episodes' rollout archive written just before it as a collect phase's is (rollout_latest.npz),
    with saves in line and in the background; the median over the steps after the first of the time
    from a step's end to the next step's start, and the bytes a step wrote."""
    runner = Runner(cfg, seeds)
    template = runner.template()
    rng = np.random.default_rng(0)
    tree = jax.tree.map(lambda t: jnp.asarray(rng.normal(size=t.shape).astype(t.dtype)), template)
    directory = Path(directory)
    nbytes = sum(x.nbytes for x in jax.tree.leaves(tree))
    s, rs, d = _save_restore(cfg, directory, tree, template, repeats)
    job = _hold_job(runner, tree, directory, rng, repeats, step_s)
    loop_io, written = _loop_io(job, directory)
    shutil.rmtree(directory, ignore_errors=True)
    return {"bench": "checkpoint", "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
            "seeds": seeds, "mbytes": round(nbytes / 2**20, 1), "save_s": round(s, 3), "restore_s": round(rs, 3),
            "checksum_s": round(d, 3), "checksum_share_of_save": round(d / s, 3),
            "checksum_share_of_restore": round(d / rs, 3), "step_s": step_s,
            "loop_io_inline_s": round(loop_io[False], 3), "loop_io_background_s": round(loop_io[True], 3),
            "rollout_archive_s": round(statistics.median(job.archive_s), 3), "new_episodes_per_step": job.new,
            "mbytes_written_per_step": round(written / 2**20, 1)}


def _save_restore(cfg: Config, directory, tree, template, repeats: int) -> tuple[float, float, float]:
    """The best of `repeats` (save s, restore s, checksums s) of `tree`."""
    save, restore, digest = [], [], []
    for _ in range(repeats):
        shutil.rmtree(directory, ignore_errors=True)
        t0 = time.perf_counter()
        checkpoint.save(directory, 1, tree, cfg)
        save.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        jax.block_until_ready(checkpoint.restore(directory, template, 1))
        restore.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        checkpoint._digests(tree)
        digest.append(time.perf_counter() - t0)
    return min(save), min(restore), min(digest)


def _loop_io(job, directory) -> tuple[dict, float]:
    """The host loop over `job`, saving in line then in the background: {background: median I/O s
    a step after the first}, and the median bytes a step wrote."""
    loop_io, sizes = {}, []
    size = lambda: sum(f.stat().st_size for f in (directory / "checkpoints").rglob("*") if f.is_file())
    for background in (False, True):
        shutil.rmtree(directory, ignore_errors=True)
        res = host.run(job, host.Options(directory, progress=False, video=False, background_saves=background,
                                         on_saved=None if background else lambda done: sizes.append(size())))
        loop_io[background] = statistics.median(t["io_s"] for t in res.timings[1:])
    return loop_io, statistics.median(b - a for a, b in zip(sizes, sizes[1:]))  # a step after the first


def _hold_job(runner, tree, directory, rng, repeats: int, step_s: float):
    """The host loop's job over `tree` (`runner`'s seeds and robot): 1 + `repeats` steps, each
    waiting `step_s` and adding loop.episodes_per_round random episodes, with their rollout archive
    (timed in .archive_s)."""
    cfg, seeds, nq = runner.cfg, runner.size, runner.robot.mj_model.nq
    new, capacity = cfg.loop.episodes_per_round, tree.buffer.obs.shape[1]

    class Hold(host.Job):
        kind, labels, ident, sliced = "model", [{"seed": s} for s in range(seeds)], {}, loop.EPISODE_ARRAYS
        steps = [f"wait {i}" for i in range(1 + repeats)]

        def init(self):
            return tree

        def archive(self, eps):
            t0 = time.perf_counter()
            results.save_rollout(directory, eps, 0, cfg.robot)
            self.archive_s.append(time.perf_counter() - t0)

        def step(self, i, state, emit):
            time.sleep(step_s)
            slots = jnp.arange(i * new, (i + 1) * new) % capacity
            b = state.buffer
            b = b.replace(obs=b.obs.at[:, slots].set(jnp.asarray(rng.normal(size=b.obs[:, slots].shape), b.obs.dtype)),
                          actions=b.actions.at[:, slots].set(
                              jnp.asarray(rng.normal(size=b.actions[:, slots].shape), b.actions.dtype)))
            # the new episodes' rollout archive, as a collect phase hands it over (qpos: zeros)
            eps = types.SimpleNamespace(obs=b.obs[:, slots], true_obs=b.obs[:, slots], actions=b.actions[:, slots],
                                        qpos=np.zeros(b.obs[:, slots].shape[:-1] + (nq,), np.float32),
                                        length=b.length[:, slots])
            return host.StepResult(state.replace(buffer=b), [], "", (lambda: self.archive(eps),))
    Hold.cfg = cfg
    job = Hold()
    job.new, job.archive_s = new, []
    return job


@contextlib.contextmanager
def compiles():
    """Every XLA compilation while inside: yields a dict {function name: [compiles, seconds]} that
    fills as they happen (any thread), and "cache hits": how many came from the persistent cache."""
    seen: dict = {"cache hits": 0}

    def duration(event, secs, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            record = seen.setdefault(kw.get("fun_name", "?"), [0, 0.0])
            record[0] += 1
            record[1] += secs

    def event(name, **kw):
        if name == "/jax/compilation_cache/cache_hits":
            seen["cache hits"] += 1

    jax.monitoring.register_event_duration_secs_listener(duration)
    jax.monitoring.register_event_listener(event)
    try:
        yield seen
    finally:
        jax.monitoring.unregister_event_duration_listener(duration)
        jax.monitoring.unregister_event_listener(event)


def compile_summary(seen: dict) -> dict:
    """compiles()'s record as a row: totals, the functions compiled more than once, the largest."""
    fns = {k: v for k, v in seen.items() if k != "cache hits"}
    big = sorted(fns.items(), key=lambda kv: -kv[1][1])
    return {"count": sum(c for c, _ in fns.values()), "s": round(sum(t for _, t in fns.values()), 2),
            "cache_hits": seen["cache hits"], "functions": len(fns),
            "more_than_once": {k: c for k, (c, _) in sorted(fns.items()) if c > 1},
            "largest": {k: [c, round(t, 2)] for k, (c, t) in big[:8]}}


def bench_protocol(cfg: Config, seeds: int, directory, ahead: bool = True) -> dict:
    """Where the time of one learning run (`train --preset ...`, `seeds` vmapped seeds) goes. Every
    phase of the protocol runs as `train` runs it, device-synchronised and timed: a phase kind's
    first call includes its compile. Host I/O (a checkpoint, the rollout archive, the metrics rows)
    is timed once per phase. Inside a collect phase, the planner's and the simulator's shares are
    measured alone at the same batch (seeds x episodes per round) and scaled to the phase's cycles.
    ahead: compile the train and collect phases during exploration, as `train` does."""
    directory = Path(directory)
    shutil.rmtree(directory, ignore_errors=True)
    t0 = time.perf_counter()
    with compiles() as seen:
        job = LearnJob(cfg, seed_keys(0, seeds), seed_knobs(cfg, seeds), [{"seed": s} for s in range(seeds)],
                       compile_ahead=ahead)
        built = time.perf_counter() - t0
        res = host.run(job, host.Options(directory, progress=False, video=False))
    shutil.rmtree(directory, ignore_errors=True)
    setup = built + res.setup_s  # building the phases, the first state and the compiles started ahead
    calls: dict[str, list[float]] = {"explore": [], "train": [], "collect": []}
    for tm in res.timings:
        calls[tm["step"]].append(tm["run_s"])
    io = [tm["io_s"] for tm in res.timings]
    rows = res.rows

    def phase(name):
        c = calls[name]
        later = statistics.median(c[1:]) if len(c) > 1 else None
        return {"calls": len(c), "first_s": round(c[0], 2), "later_s": None if later is None else round(later, 3),
                "total_s": round(sum(c), 2), "compile_s": None if later is None else round(c[0] - later, 2)}

    batch = seeds * cfg.loop.episodes_per_round
    cycles = math.ceil(cfg.episode_steps / cfg.mpc.replan_every)
    plan = bench_plan(cfg, batch, repeats=5, chain=False)
    sim = bench_step(cfg, batch, cfg.mpc.replan_every * cycles, repeats=2)
    collect_later = phase("collect")["later_s"]
    plan_s = cycles * plan["median_ms"] / 1e3
    last = [r for r in rows if r["episode"] == rows[-1]["episode"]]  # the last episode
    return {"bench": "protocol", "device": str(jax.devices()[0].device_kind), "platform": jax.default_backend(),
            "seeds": seeds, "phases": len(loop.phases(cfg)), "compile_ahead": ahead,
            "rollout": cfg.cem.rollout, "physics": sim["impl"], "setup_s": round(setup, 2),
            "compiles": compile_summary(seen),
            "explore": phase("explore"), "train": phase("train"), "collect": phase("collect"),
            "host_io_s": round(sum(io), 2), "host_io_per_phase_s": round(statistics.median(io), 3),
            "wall_s": round(setup + sum(map(sum, calls.values())) + sum(io), 1),
            "collect_split": {"plans_per_episode": cycles, "batch": batch, "plan_ms": plan["median_ms"],
                              "planning_s": round(plan_s, 2), "simulation_s": sim["run_s"],
                              "other_s": None if collect_later is None else round(collect_later - plan_s - sim["run_s"], 2)},
            "last_episode": {"speed": [r["mean_speed_const"] for r in last], "fell": [r["fell"] for r in last]},
            "curve": _curve(rows)}


def _curve(rows: list[dict]) -> dict:
    """The learning curve over seeds: each episode's median, lowest and highest speed and its falls."""
    by_ep: dict[int, list[dict]] = {}
    for r in rows:
        by_ep.setdefault(int(r["episode"]), []).append(r)
    eps = sorted(by_ep)
    speeds = [[float(r["mean_speed_const"]) for r in by_ep[e]] for e in eps]
    return {"episode": eps, "median_speed": [round(statistics.median(v), 3) for v in speeds],
            "min_speed": [round(min(v), 3) for v in speeds], "max_speed": [round(max(v), 3) for v in speeds],
            "falls": [int(sum(bool(r["fell"]) for r in by_ep[e])) for e in eps]}
