"""Learning on an external robot (mjx_mbrl/external.py) through the CLI: the smoke protocol on
PyBullet's Minitaur writes the in-graph learner's files, its checkpoint loads like any `train`
run's (so MJX zero-shot planning can reuse a model learned in PyBullet), and bad input is one line."""

import json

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
    # the model was trained on PyBullet's data: its normaliser holds the data's statistics
    assert float(np.abs(np.asarray(rs.train.best.norm.x_mean)).max()) > 0.1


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
