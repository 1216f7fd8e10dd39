"""Learning on an external robot (mjx_mbrl/external.py) through the CLI: the smoke protocol on
PyBullet's Minitaur writes the in-graph learner's files, its checkpoint loads like any `train`
run's (MJX zero-shot planning reuses the model learned in PyBullet), and bad input is one line."""

import json

import jax
import numpy as np
import pytest

pytest.importorskip("pybullet")

from mjx_mbrl.cli import main as cli  # noqa: E402
from mjx_mbrl.run import runner


@pytest.fixture(scope="module")
def pybullet_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pb") / "run"
    assert cli.main(["train", "--robot", "pybullet", "--preset", "smoke", "--out", str(out), "--no-progress"]) == 0
    return out


def test_protocol_on_pybullet_writes_rows_and_a_loadable_checkpoint(pybullet_run):
    rows = [json.loads(x) for x in (pybullet_run / "metrics.jsonl").read_text().splitlines()]
    assert [r["episode"] for r in rows] == [0, 1, 2, 3]  # smoke: 1 exploration + 3 MPC episodes
    assert [r["kind"] for r in rows] == ["explore", "collect", "collect", "collect"]
    assert all(0 < r["length"] <= 100 for r in rows) and rows[-1]["env_steps"] == sum(r["length"] for r in rows)
    cfg, rs, meta = runner.load_run(pybullet_run)
    assert meta.robot == "PyBulletMinitaur" and int(rs.episodes[0]) == 4
    # the buffer holds the episodes the rows describe: each one's mean forward speed (the rows
    # read PyBullet's true states, the buffer what was observed: the same on this ideal robot)
    buf = jax.tree.map(lambda x: np.asarray(x[0]), rs.buffer)
    assert buf.length.shape[0] == 4  # smoke: episode e in slot e
    for e in range(4):
        n = int(buf.length[e])
        assert n == rows[e]["length"]
        assert float(buf.obs[e, 1:n + 1, 0].mean()) == pytest.approx(rows[e]["mean_speed"], rel=1e-4, abs=1e-5)


def test_mjx_zero_shot_plans_through_the_model_learned_on_pybullet(pybullet_run, tmp_path):
    """The PyBullet run's checkpoint is a `train` checkpoint: MJX plans a new task through its model."""
    from mjx_mbrl.run import zeroshot

    summary = zeroshot.zero_shot(pybullet_run, "backward", episodes=1, seeds=1, out=tmp_path / "zs", video=False)
    rows = [json.loads(x) for x in (tmp_path / "zs" / "metrics.jsonl").read_text().splitlines()]
    assert summary["source"] == "the trained model of checkpoint step 4/4" and [r["task"] for r in rows] == ["backward"]
    assert rows[0]["length"] > 0


def test_bad_robot_input_is_one_line(tmp_path, capsys):
    assert cli.main(["train", "--robot", "pybullet", "--preset", "smoke", "--seeds", "2",
                     "--out", str(tmp_path / "a")]) == 2
    assert "one seed" in capsys.readouterr().err
    assert cli.main(["train", "--robot", "pybullet", "--preset", "smoke", "--set", "robot.control_dt=0.0065",
                     "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "whole number of PyBullet steps" in err
    with pytest.raises(SystemExit):
        cli.main(["train", "--robot", "bullet"])
    assert "invalid choice: 'bullet'" in capsys.readouterr().err


def test_a_second_run_into_the_same_folder_is_refused(pybullet_run, capsys):
    before = (pybullet_run / "metrics.jsonl").read_bytes()
    assert cli.main(["train", "--robot", "pybullet", "--preset", "smoke", "--out", str(pybullet_run), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "already holds a run" in err
    assert (pybullet_run / "metrics.jsonl").read_bytes() == before


class _Stop(Exception):
    pass


@pytest.mark.equality
def test_a_pybullet_run_stopped_after_a_phase_resumes_to_the_same_rows(pybullet_run, tmp_path, capsys):
    """Stopped right after its second checkpoint (exploration, then training), then resumed with
    --resume: the same rows as the run never stopped (PyBullet is deterministic given the seeds),
    and the same final model."""
    out = tmp_path / "run"
    args = ["train", "--robot", "pybullet", "--preset", "smoke", "--out", str(out), "--no-progress"]

    def stop(done):
        if done == 2:
            raise _Stop
    with pytest.raises(_Stop):
        cli.main(args, on_saved=stop)
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 1  # the exploration episode
    assert cli.main(args + ["--resume"]) == 0
    assert "resuming after phase 2/4" in capsys.readouterr().err
    assert (out / "metrics.jsonl").read_text() == (pybullet_run / "metrics.jsonl").read_text()
    _, rs, _ = runner.load_run(out)
    _, ref, _ = runner.load_run(pybullet_run)
    for a, b in zip(jax.tree.leaves(rs.train.best), jax.tree.leaves(ref.train.best)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_tg_enabled_false_explores_pybullet_without_the_tg(tmp_path):
    """--set tg.enabled=false reaches the PyBullet run: the host robot takes leg poses (its action
    space is the direct one) and the exploration episode's actions hold every phase rate at the
    fixed nominal value, as the in-graph learner's do (with the TG they vary around it)."""
    from mjx_mbrl.core.config import Config
    from mjx_mbrl.robots.hostenv import PyBulletMinitaur
    from mjx_mbrl.sim import tg

    out = tmp_path / "notg"
    assert cli.main(["train", "--robot", "pybullet", "--preset", "smoke", "--set", "tg.enabled=false",
                     "--set", "loop.total_episodes=1", "--out", str(out), "--no-progress"]) == 0
    cfg, rs, _ = runner.load_run(out)
    n = int(rs.buffer.length[0, 0])
    rates = np.asarray(rs.buffer.actions[0, 0, :n, 8:])
    assert n > 10 and np.all(rates == np.float32(cfg.tg.nominal_rate))
    legs = np.asarray(rs.buffer.actions[0, 0, :n, :8])
    low, high = (np.asarray(b) for b in tg.direct_bounds(cfg.robot, cfg.tg))
    assert np.all(legs >= low[:8]) and np.all(legs <= high[:8]) and legs.std() > 0.01
    env = PyBulletMinitaur(Config.smoke().override(["tg.enabled=false"]).validate())
    np.testing.assert_array_equal(env.action_space.low, low)
    env.close()


def test_a_pybullet_run_starts_from_an_mjx_model_and_its_data(smoke_run, tmp_path, capsys):
    """--init-from the smoke MJX run (its run 1) with its 2 newest episodes as prior data and no
    exploration: the first round plans with that model (checkpoint 1, before any training on
    PyBullet, holds its TrainState exactly); the buffer (first in, first out, 4 slots) ends with the
    prior's newest episode and the robot's 3; the rows count the robot's episodes only; the
    checkpoints record the prior; stopped after its first checkpoint and resumed, it writes the same
    rows; a resume naming another prior, a folder that is not a run and a prior of another model
    shape or observation layout are refused in one line."""
    from mjx_mbrl.io import checkpoint as C
    from mjx_mbrl.model import buffer as B

    out = tmp_path / "adapt"
    base = ["train", "--robot", "pybullet", "--preset", "smoke", "--set", "explore.episodes=0",
            "--set", "loop.total_episodes=3", "--out", str(out), "--no-progress", "--no-video"]
    args = base + ["--init-from", str(smoke_run[0]), "--init-run", "1", "--prior-episodes", "2"]
    assert cli.main(args) == 0
    rows = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [(r["episode"], r["kind"]) for r in rows] == [(0, "collect"), (1, "collect"), (2, "collect")]
    _, prior, _ = runner.load_run(smoke_run[0])
    one = jax.tree.map(lambda x: np.asarray(x[1]), prior)
    cfg, rs, meta = runner.load_run(out)
    assert meta.ident["prior"] == {"path": str(smoke_run[0].resolve()), "run": 1, "step": 4, "episodes": 2}
    first = C.restore(out / "checkpoints", runner.Runner(cfg, 1).template(), 1)
    for a, b in zip(jax.tree.leaves(first.train), jax.tree.leaves(one.train)):
        np.testing.assert_array_equal(np.asarray(a)[0], b)
    buf = jax.tree.map(lambda x: np.asarray(x[0]), rs.buffer)
    order = np.argsort(np.asarray(B.episode_ids(buf)))  # slots, oldest first
    newest_prior = np.argsort(np.asarray(B.episode_ids(one.buffer)))[-1]
    np.testing.assert_array_equal(buf.obs[order[0]], one.buffer.obs[newest_prior])
    for slot, r in zip(order[1:], rows):
        n = int(buf.length[slot])
        assert n == r["length"] and float(buf.obs[slot, 1:n + 1, 0].mean()) == pytest.approx(r["mean_speed"], rel=1e-4, abs=1e-5)
    assert int(rs.episodes[0]) == 3 and int(rs.env_steps[0]) == sum(r["length"] for r in rows)
    # killed after its first checkpoint (the prior's round), resumed: the rows of the run never stopped
    stopped = base[:-4] + ["--out", str(tmp_path / "stopped")] + args[len(base):]

    def stop(done):
        if done == 1:
            raise _Stop
    with pytest.raises(_Stop):
        cli.main(stopped, on_saved=stop)
    assert cli.main(stopped + ["--resume"]) == 0
    assert (tmp_path / "stopped" / "metrics.jsonl").read_text() == (out / "metrics.jsonl").read_text()
    (tmp_path / "not_a_run").mkdir()
    capsys.readouterr()
    refusals = [(base + ["--init-from", str(smoke_run[0]), "--init-run", "0", "--resume"], "other"),
                (base[:-4] + ["--out", str(tmp_path / "n"), "--init-from", str(tmp_path / "not_a_run")], "not_a_run"),
                (base[:-4] + ["--out", str(tmp_path / "l"), "--init-from", str(smoke_run[0]), "--set", "robot.history=2"],
                 "robot.history"),
                (base[:-4] + ["--out", str(tmp_path / "b"), "--init-from", str(smoke_run[0]), "--init-run", "5"],
                 "holds runs 0..1"),
                (base[:-4] + ["--out", str(tmp_path / "c"), "--init-from", str(smoke_run[0]), "--prior-episodes", "9"],
                 "--prior-episodes 9"),
                (base[:-4] + ["--out", str(tmp_path / "d"), "--init-from", str(smoke_run[0]), "--set", "model.hidden=16"],
                 "model.hidden"),
                (base[:-4] + ["--out", str(tmp_path / "d2"), "--init-from", str(smoke_run[0]), "--set", "model.ensemble=2"],
                 "model.ensemble"),
                (base[:-4] + ["--out", str(tmp_path / "e")], "explore.episodes=0 needs a model"),
                (base[:-4] + ["--out", str(tmp_path / "w"), "--init-from", str(smoke_run[0]), "--set",
                              "model.prior_weight=0.5"], "model.prior_weight weighs a prior's episodes"),
                (["train", "--preset", "smoke", "--set", "model.prior_weight=0.5", "--out", str(tmp_path / "w2")],
                 "model.prior_weight weighs a prior's episodes"),
                (["train", "--preset", "smoke", "--set", "model.finetune=last", "--out", str(tmp_path / "f2")],
                 "model.finetune=last keeps a prior model's hidden layers"),
                (base[:-4] + ["--out", str(tmp_path / "h"), "--prior-episodes", "2"], "need --init-from"),
                (["train", "--preset", "smoke", "--set", "explore.episodes=0", "--set", "loop.total_episodes=3",
                  "--out", str(tmp_path / "f")], "explore.episodes=0 needs a model"),
                (["train", "--preset", "smoke", "--init-from", str(smoke_run[0]), "--out", str(tmp_path / "g")],
                 "--init-from starts a --robot pybullet run")]
    for argv, match in refusals:
        assert cli.main(argv) == 2, argv
        err = [l for l in capsys.readouterr().err.strip().splitlines() if not l.startswith("resuming")]
        assert len(err) == 1 and match in err[0], (argv, err)
