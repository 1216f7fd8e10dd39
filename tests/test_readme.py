"""The README's Python examples run as written, in this process, on a real smoke `train` output
standing in for runs/train, and give what the README says they give. The Brax PPO example is left
out: its million steps are the baselines' job (tests/test_baselines.py runs the same trainer at
smoke sizes)."""

import json
import math
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def _robot_example(ns, smoke_run):
    """256 paper-preset robots reset (each seed its own draw) and stepped once under the TG."""
    s = ns["states"]
    assert s.obs.shape == (256, 18) and np.all(np.asarray(s.t) == 1) and not np.asarray(s.done).any()
    assert len({tuple(np.round(np.asarray(o), 6)) for o in s.obs}) == 256
    assert np.all((np.asarray(s.data.qpos[:, 2]) > 0.1) & (np.asarray(s.data.qpos[:, 2]) < 0.3))  # standing


def _model_example(ns, smoke_run):
    """The predicted change is the model's on that input (seed 0's weights and normaliser from the
    checkpoint), and the zero-shot run went backward's way: its rows are the backward task's."""
    from mjx_mbrl.run import runner

    _, rs, _ = runner.load_run(smoke_run[0])
    cfg = runner.trained_config(smoke_run[0])
    from mjx_mbrl.model import dynamics

    p0 = jax.tree.map(lambda x: x[0], rs.train.best)
    want = dynamics.build(cfg).delta(p0, jnp.zeros((4, 18)), jnp.zeros(12))
    np.testing.assert_array_equal(np.asarray(ns["delta"]), np.asarray(want))
    assert ns["delta"].shape == (14,) and ns["meta"].runs == 2
    rows = [json.loads(l) for l in Path("runs/backward/metrics.jsonl").read_text().splitlines()]
    assert ns["summary"]["task"] == "backward" and [r["task"] for r in rows] == ["backward"]
    # the backward ramp's target at the episode's end (the smoke episode ends inside the ramp)
    t = cfg.task
    assert ns["summary"]["desired_speed_const"] == pytest.approx(t.backward_speed * min(t.episode_time / t.ramp_time, 1))


def _task_example(ns, smoke_run):
    """The registered task rewards what its terms say: -|v - 0.3| - 0.1 |roll - 0.1 sin 2t|."""
    from mjx_mbrl.core import tasks
    from mjx_mbrl.core.config import TaskConfig

    hist = np.zeros((4, 18), np.float32)
    hist[-1, 0], hist[-1, 3] = 0.5, 0.2
    r, terms = tasks.reward(jnp.asarray(hist), jnp.zeros(12), 1.0, TaskConfig(name="sway"), 0.006)
    assert float(r) == pytest.approx(-0.2 - 0.1 * abs(0.2 - 0.1 * math.sin(2.0)), rel=1e-5)
    assert float(tasks.desired_speed(jnp.float32(2.0), TaskConfig(name="sway"))) == pytest.approx(0.3)


CHECKS = {"robot.reset": _robot_example, "zero_shot(": _model_example, "register_task(": _task_example}


def test_the_readme_has_its_examples():
    assert len(BLOCKS) == 4 and sum("ppo.train(" in b for b in BLOCKS) == 1
    assert all(sum(k in b for b in BLOCKS) == 1 for k in CHECKS)


@pytest.mark.parametrize("i", [i for i, b in enumerate(BLOCKS) if "ppo.train(" not in b])
def test_readme_example_gives_what_it_says(i, smoke_run, tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "train").symlink_to(smoke_run[0])
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(BLOCKS[i], f"README.md example {i + 1}", "exec"), ns)
    (check,) = [f for k, f in CHECKS.items() if k in BLOCKS[i]]
    check(ns, smoke_run)
