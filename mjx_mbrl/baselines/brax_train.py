"""Model-free baselines on the same robot (paper Fig. 7): Brax's PPO and SAC trainers on
`brax_env.MinitaurEnv`, seeds one after another, with metrics.jsonl, an orbax checkpoint of the
policies, a learning curve, a rollout file and a video of the final policy.

Hyperparameters are a learner's section (baselines/config.py: `Learners.ppo` / `.sac`, with
where their defaults come from). Brax 0.14.2 calls `jax.device_put_replicated`, which JAX 0.10 removed; `brax_compat`
puts back an equivalent (as brax's main branch does it) until a brax release carries the fix.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_mbrl.io import checkpoint, results
from mjx_mbrl.run import host
from mjx_mbrl.learn import loop
from mjx_mbrl.baselines.config import SECTION_OF, SECTIONS, Learner
from mjx_mbrl.core import overrides, streams
from mjx_mbrl.core.config import Config, ConfigError
from mjx_mbrl.core.rollout import rollout
from mjx_mbrl.core.metrics import episode_metrics, episode_metrics_fn
from mjx_mbrl.core import tasks
from mjx_mbrl.io import plots
from mjx_mbrl.io.render import render_or_warn

ALGOS = SECTIONS


def device_put_replicated(x, devices):
    """`x` stacked once per device along a new leading axis, that axis sharded over a one-axis
    mesh of `devices`: what the removed `jax.device_put_replicated` returned."""
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    sharding = NamedSharding(Mesh(np.array(devices), ("i",)), PartitionSpec("i"))
    return jax.device_put(jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x), sharding)


def brax_compat() -> None:
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = device_put_replicated
    from brax.training import acting

    if not getattr(acting.Evaluator.run_evaluation, "_one_layout", False):
        run_evaluation = acting.Evaluator.run_evaluation

        def one_layout(self, policy_params, *args, **kwargs):
            # Brax evaluates the initial policy, whose parameters hold a weakly typed float32 scalar,
            # then trained ones, where it is strongly typed: a second compile of the whole evaluation
            # unroll, as costly as the first. Host copies have one type (and one layout) every time.
            return run_evaluation(self, jax.tree.map(np.asarray, policy_params), *args, **kwargs)

        one_layout._one_layout = True
        acting.Evaluator.run_evaluation = one_layout


def check_args(hp: Learner, steps: int, seeds: int) -> None:
    if seeds < 1:
        raise ConfigError(f"--seeds must be positive, got {seeds}")
    if steps < hp.min_steps:
        raise ConfigError(f"--steps ({steps}) is below one {hp.algo.upper()} training batch ({hp.min_steps} env "
                          f"steps = {hp.one_batch})")


def networks(hp: Learner):
    """Brax's network factory for the learner with its layer sizes."""
    if hp.algo == "ppo":
        from brax.training.agents.ppo import networks as ppo_networks

        return functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=hp.policy_hidden,
                                 value_hidden_layer_sizes=hp.value_hidden)
    from brax.training.agents.sac import networks as sac_networks

    return functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=hp.hidden)


def _built(hp: Learner, env):
    from brax.training.acme import running_statistics

    return networks(hp)(env.observation_size, env.action_size,
                               preprocess_observations_fn=running_statistics.normalize)


def params_template(hp: Learner, env):
    """Abstract policy parameters as the trainer returns them: (normalizer, policy[, value])."""
    from brax.training.acme import running_statistics, specs

    nets = _built(hp, env)

    def init(key):
        norm = running_statistics.init_state(specs.Array((env.observation_size,), jnp.dtype("float32")))
        if hp.algo == "ppo":
            return norm, nets.policy_network.init(key), nets.value_network.init(key)
        return norm, nets.policy_network.init(key)
    return jax.eval_shape(init, jax.random.PRNGKey(0))


def make_policy(hp: Learner, env, params):
    """Deterministic policy(obs (O,), key) -> action in [-1, 1]^A for one seed's `params`."""
    nets = _built(hp, env)
    if hp.algo == "ppo":
        from brax.training.agents.ppo.networks import make_inference_fn
    else:
        from brax.training.agents.sac.networks import make_inference_fn
    policy = make_inference_fn(nets)(tuple(params), deterministic=True)
    return lambda obs, key: policy(obs, key)[0]


def train_seed(cfg: Config, hp: Learner, env, steps: int, seed: int, on_eval):
    """One Brax training run; on_eval(env_steps, metrics) at each evaluation. Returns the params."""
    brax_compat()
    common = dict(environment=env, num_timesteps=steps, episode_length=cfg.episode_steps, seed=seed,
                  normalize_observations=True, network_factory=networks(hp), deterministic_eval=True,
                  progress_fn=on_eval)
    if hp.algo == "ppo":
        from brax.training.agents.ppo import train as ppo

        p = hp
        _, params, _ = ppo.train(
            **common, num_envs=p.num_envs, batch_size=p.batch_size, num_minibatches=p.num_minibatches,
            unroll_length=p.unroll_length, num_updates_per_batch=p.num_updates_per_batch,
            discounting=p.discounting, learning_rate=p.learning_rate, entropy_cost=p.entropy_cost,
            clipping_epsilon=p.clipping_epsilon, gae_lambda=p.gae_lambda, max_grad_norm=p.max_grad_norm,
            reward_scaling=p.reward_scaling, num_evals=p.num_evals, num_eval_envs=p.num_eval_envs)
    else:
        from brax.training.agents.sac import train as sac

        s = hp
        _, params, _ = sac.train(
            **common, num_envs=s.num_envs, batch_size=s.batch_size, grad_updates_per_step=s.grad_updates_per_step,
            discounting=s.discounting, learning_rate=s.learning_rate, tau=s.tau, reward_scaling=s.reward_scaling,
            min_replay_size=s.min_replay_size, max_replay_size=min(s.max_replay_size, steps),
            num_evals=s.num_evals, num_eval_envs=s.num_eval_envs)
    return tuple(params)


def eval_row(env_steps: int, metrics: dict) -> dict:
    """A metrics row from Brax's evaluator (means over its episodes of per-episode sums)."""
    m = {k: float(np.asarray(v)) for k, v in metrics.items() if k.startswith(("eval/", "training/sps"))}
    const = m["eval/episode_const_steps"]
    sps = {"train_sps": round(m["training/sps"])} if "training/sps" in m else {}
    return {**sps, "env_steps": int(env_steps), "return": round(m["eval/episode_reward"], 5),
            "task_return": round(m["eval/episode_task_return"], 5),
            "mean_speed_const": round(m["eval/episode_speed_const"] / const, 5) if const > 0 else None,
            "fall_rate": round(m["eval/episode_fell"], 4), "episode_length": round(m["eval/avg_episode_length"], 1)}


# -- running learned policies: the project's episode records and metrics --------------------------------


def policy_episode(env, policy, key) -> loop.Episode:
    """One episode of a policy in the (unwrapped) environment, recorded as the learning loop
    records its episodes (so `episode_metrics` and `render` apply)."""
    k_reset, k_act = jax.random.split(key)
    s0 = env.reset(k_reset)

    def step(carry, k):  # carry: (env state, the action it last executed)
        u = policy(carry[0].obs, k)
        return env.step(carry[0], u), env.robot_action(u)

    def record(carry, k):
        return loop.frame(carry[0].pipeline_state), carry[1]

    carry0 = (s0, jnp.zeros(12, jnp.float32))
    steps, actions = rollout(step, carry0, jax.random.split(k_act, env.episode_steps), record)[1]
    return loop.assemble_episode(loop.frame(s0.pipeline_state), steps, actions)


def evaluate(hp: Learner, env, stacked, keys) -> loop.Episode:
    """Episodes (seeds, E) of each seed's deterministic policy (stacked params, keys (seeds, E, 2)).
    One seed at a time through one compiled function, so that any number of seeds (a resumed run
    with one more) reuses the same compile."""
    one = _evaluator(hp, env)
    eps = [one(jax.tree.map(lambda x, s=s: x[s], stacked), keys[s]) for s in range(keys.shape[0])]
    return jax.tree.map(lambda *x: jnp.stack(x), *eps)


@functools.lru_cache(maxsize=8)
def _evaluator(hp: Learner, env):
    """One seed's deterministic episodes, jitted once per (learner, environment): a later
    evaluation in the same process (a restored policy, zero-shot) reuses the trace and compile."""
    return jax.jit(jax.vmap(lambda p, k: policy_episode(env, make_policy(hp, env, p), k), in_axes=(None, 0)))


def fall_return(cfg: Config, ret, length, fell):
    """The return with a fall scored as standing still after it (`tasks.fall_penalty`), as the
    environment's reward sums it; arrays of any matching shapes."""
    penalty = np.asarray(tasks.fall_penalty(cfg.task, cfg.robot.control_dt, cfg.episode_steps))
    return np.asarray(ret) + np.where(np.asarray(fell), penalty[np.asarray(length)], 0.0)


@functools.lru_cache(maxsize=8)
def make_env(cfg: Config):
    """The Brax environment of `cfg` (one per config in a process: it holds no state between calls)."""
    from mjx_mbrl.baselines.brax_env import MinitaurEnv

    return MinitaurEnv(cfg)


# -- the `mjx-mbrl baseline` run ------------------------------------------------------------------------


class BaselineJob(host.Job):
    """`seeds` Brax trainings one after another: one host-loop step per seed, a checkpoint of the
    policies so far after each (a killed run resumes with the next seed)."""

    kind, unit = "policy", "seed"

    def __init__(self, cfg: Config, hp: Learner, steps: int, seeds: int, seed0: int, final_episodes: int = 4):
        check_args(hp, steps, seeds)
        algo = hp.algo
        self.cfg, self.hp, self.algo, self.total, self.seed0 = cfg, hp, algo, steps, seed0
        self.final_episodes = final_episodes
        self.env = make_env(cfg)
        self.steps = [f"{algo} seed {s}" for s in range(seeds)]
        self.labels = [{"algo": algo, "seed": s} for s in range(seeds)]
        self.ident = {"algo": algo, "steps": steps, "seed0": seed0, "learner": dataclasses.asdict(hp)}
        self.t_start = time.perf_counter()

    def init(self):
        return []

    def resumes(self, meta) -> bool:  # more seeds than before: the finished ones stay
        return meta.steps == self.steps[: len(meta.steps)] and meta.done <= len(self.steps)

    def template(self, done, meta):
        return _stack_template(params_template(self.hp, self.env), done)

    def stored(self, done_params):
        return jax.tree.map(lambda *x: jnp.stack(x), *done_params)

    def restored(self, stacked, meta):
        return [jax.tree.map(lambda x, i=i: x[i], stacked) for i in range(meta.done)]

    def step(self, s, done_params, emit):
        t0 = time.perf_counter()

        def on_eval(n, metrics):
            row = {"algo": self.algo, "seed": s, **eval_row(n, metrics), "wall_s": round(time.perf_counter() - t0, 1)}
            emit([row], f"return={row['return']:.3f} speed={row['mean_speed_const']} falls={row['fall_rate']}")

        params = train_seed(self.cfg, self.hp, self.env, self.total, self.seed0 + s, on_eval)
        return done_params + [params], [], ""

    def finish(self, res: host.Result, opts: host.Options) -> dict:
        cfg, algo, env, rows, out = self.cfg, self.algo, self.env, res.rows, Path(opts.out)
        seeds = len(self.steps)
        wall = time.perf_counter() - self.t_start
        stacked = self.stored(res.state)
        keys = jax.vmap(lambda s: jax.random.split(streams.stream(self.seed0, streams.BASELINE_EVAL + s),
                                                   self.final_episodes))(jnp.arange(seeds))
        eps = evaluate(self.hp, env, stacked, keys)
        m = jax.tree.map(np.asarray, episode_metrics_fn(cfg)(eps))
        m["fall_return"] = fall_return(cfg, m["return"], m["length"], m["fell"])
        results.save_rollout(out, eps, 0, cfg.robot)
        plots.plot_baseline_curve(out / "learning_curve.png", rows, title=f"{algo.upper()} on the Minitaur ({cfg.task.name})")
        files = ["metrics.jsonl", "checkpoints", "learning_curve.png", "rollout_latest.npz", "summary.json"]
        if opts.video and render_or_warn(out / "final_policy.mp4", env.robot.mj_model, np.asarray(eps.qpos[0, 0]),
                                         cfg.robot.control_dt):
            files.append("final_policy.mp4")
        summary = {"algo": algo, "task": cfg.task.name, "tg": cfg.tg.enabled, "seeds": seeds, "steps": self.total,
                   "env_steps": max(r["env_steps"] for r in rows) if rows else 0, "wall_s": round(wall, 1),
                   "final": {"episodes_per_seed": self.final_episodes,
                             "return": _round(m["fall_return"].mean()), "task_return": _round(m["return"].mean()),
                             "mean_speed_const": _round(m["mean_speed_const"].mean()),
                             "falls": int(m["fell"].sum()),
                             "return_per_seed": [_round(v) for v in m["fall_return"].mean(1)]},
                   "files": files}
        results.write_json(out / "summary.json", summary)
        return summary


def run(cfg: Config, hp: Learner, steps: int, seeds: int, opts: host.Options, final_episodes: int = 4) -> dict:
    """Train `seeds` policies of learner `hp` (a section of baselines.config.Learners) one after
    another through the host loop. Writes metrics.jsonl (one row
    per evaluation), checkpoints/, learning_curve.png, rollout_latest.npz, final_policy.mp4 and
    summary.json into opts.out; returns the summary."""
    return host.run(BaselineJob(cfg, hp, steps, seeds, opts.seed, final_episodes), opts).output


def _round(x) -> float:
    return round(float(x), 4)


def _stack_template(template, n: int):
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct((n,) + x.shape, x.dtype), template)


def is_policy(path) -> bool:
    """Whether `path` (a run folder or its checkpoints/) holds a `baseline` policy checkpoint."""
    meta = checkpoint.load_meta(checkpoint.checkpoint_dir(path))[2]
    return meta is not None and meta.kind == "policy"


def _refuse_unless_policy(ckpt: Path, meta) -> None:
    """Refuses a model checkpoint."""
    if meta is None or meta.kind != "policy":
        raise checkpoint.CheckpointError(f"{ckpt} is a model checkpoint (mjx-mbrl train), not a policy checkpoint "
                                         f"(mjx-mbrl baseline)")


def policy_source(path, task: str, seeds: int, keys, overrides=()):
    """A `baseline` policy checkpoint for `run.zeroshot.zero_shot`: each evaluation seed k runs
    training seed k mod N's policy on `task`."""
    cfg, hp, stacked, meta = load_policy(path, list(overrides) + [f"task.name={task}"])
    n_train = meta.done
    params = jax.tree.map(lambda x: x[jnp.arange(seeds) % n_train], stacked)
    env = make_env(cfg)
    return cfg, lambda: evaluate(hp, env, params, keys), env.robot.mj_model, f"the {hp.algo.upper()} policy", n_train


def load_policy(path, overrides=()):
    """(config, learner, stacked params (seeds, ...), meta) from a `baseline` checkpoint alone (its newest
    intact step); the config with `overrides` applied (validated; they may not change the policy's
    input or output)."""
    ckpt = checkpoint.checkpoint_dir(path)

    def template_for(step, trained, meta):
        _refuse_unless_policy(ckpt, meta)
        return _stack_template(params_template(saved_learner(meta), make_env(trained)), meta.done)

    _, trained, meta, params = checkpoint.load(ckpt, template_for)
    cfg = trained.override(list(overrides)).validate()
    env, env0 = make_env(cfg), make_env(trained)
    if (env.observation_size, env.action_size) != (env0.observation_size, env0.action_size):
        raise ConfigError("--set: the policy's inputs and outputs must stay as trained (robot.history and "
                          "tg.enabled are fixed)")
    return cfg, saved_learner(meta), params, meta


def saved_learner(meta) -> Learner:
    """The learner's section a policy checkpoint was trained with (in its ident)."""
    section = SECTION_OF[meta.ident["algo"]]
    return overrides.from_dict(section, meta.ident["learner"])
