"""The learning loop at smoke sizes: files and keys, a round of training that predicts unseen
episodes better; --resume refuses another run (kills, damage and full disks: test_faults.py)."""

import json

import numpy as np

from mjx_mbrl.cli import main as cli
from mjx_mbrl.learn import loop
from mjx_mbrl.run import runner
from mjx_mbrl.core.config import Config

KEYS = {"seed", "episode", "env_steps", "return", "mean_speed", "tracking_error", "fell"}


def test_smoke_run_writes_every_file(smoke_run):
    out, rows = smoke_run
    cfg = Config.smoke()
    lines = [json.loads(l) for l in (out / "metrics.jsonl").read_text().splitlines()]
    assert lines == rows
    assert len(lines) == 2 * cfg.loop.total_episodes
    for r in lines:
        assert KEYS <= set(r)
    # env_steps: the valid transitions collected so far, per seed; at the end, what the buffer holds
    _, rs, _ = runner.load_run(out)
    for s in (0, 1):
        mine = [r for r in lines if r["seed"] == s]
        assert mine[-1]["env_steps"] == int(np.asarray(rs.buffer.length[s]).sum())
        assert [r["episode"] for r in mine] == list(range(cfg.loop.total_episodes))
        assert [r["kind"] for r in mine] == ["explore"] + ["collect"] * 3
    for name in ("learning_curve.png", "speed_tracking.png", "gait.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert (out / "last_episode.mp4").stat().st_size > 1000
    assert (out / "checkpoints").is_dir()
    assert len(loop.phases(cfg)) == 4


def test_resume_with_other_seed_or_config_is_refused_naming_it(smoke_run, capsys):
    """--resume continues only the run that is there: another --seed or a changed field is refused
    in one line (naming the field), and the run is left as it was."""
    out = smoke_run[0]
    before = (out / "metrics.jsonl").read_bytes()
    args = ["train", "--preset", "smoke", "--seeds", "2", "--out", str(out), "--no-video", "--no-progress", "--resume"]
    for extra, match in ((["--seed", "5"], "--seed"), (["--set", "cem.gamma=0.3"], "cem.gamma differ")):
        assert cli.main(args + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err
    assert (out / "metrics.jsonl").read_bytes() == before


def test_resume_naming_the_physics_auto_picks_is_the_same_run(smoke_run, tmp_path, capsys):
    """A run saved under sim.impl=auto (the default) resumes with `--set sim.impl=jax` where auto
    takes the JAX path (a CPU), as a run saved with jax resumes under auto: the same physics, so
    the same run; it was complete, so nothing changes."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(smoke_run[0], out)
    before = (out / "metrics.jsonl").read_bytes()
    args = ["train", "--preset", "smoke", "--seeds", "2", "--out", str(out), "--no-video", "--no-progress", "--resume"]
    assert cli.main(args + ["--set", "sim.impl=jax"]) == 0, capsys.readouterr().err
    assert (out / "metrics.jsonl").read_bytes() == before


def test_a_round_of_training_predicts_unseen_episodes_better(smoke_run):
    """The first round's model (checkpoint 2, trained on the exploration episode) against the
    untrained one (checkpoint 1) on the 3 MPC episodes collected after it (never trained on):
    one-step prediction error of the 14 physical components at least 5x lower for both seeds
    (measured: 15x and 41x on this CPU)."""
    import jax
    import jax.numpy as jnp

    from mjx_mbrl.io import checkpoint as C
    from mjx_mbrl.model import buffer as B
    from mjx_mbrl.model import network

    out = smoke_run[0]
    cfg, final, _ = runner.load_run(out)
    template, model = runner.Runner(cfg, 2).template(), network.build(cfg)
    before, after = (C.restore(out / "checkpoints", template, s).train.best for s in (1, 2))
    for s in (0, 1):
        buf = jax.tree.map(lambda x: x[s], final.buffer)  # all 4 episodes; 1-3 came after the round
        h, a, nxt, valid = B.transitions(buf, cfg.robot.history, jnp.arange(4) >= 1)
        v = np.asarray(valid)

        def error(params):
            p = jax.tree.map(lambda x: x[s], params)
            pred = jax.vmap(lambda hh, aa: model.step(p, hh, aa)[-1])(h, a)
            return np.abs(np.asarray(pred)[v, :14] - np.asarray(nxt)[v, :14]).mean()
        assert error(after) < 0.2 * error(before), (s, error(after), error(before))
