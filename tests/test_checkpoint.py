"""Checkpoints: a fresh process rebuilds the model from the checkpoint alone; wrong shapes and
damaged checkpoints are refused in one line."""

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl import buffer as B
from mjx_mbrl import checkpoint as C
from mjx_mbrl import dynamics as D
from mjx_mbrl.config import Config, ModelConfig

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    cfg = Config.smoke()
    model = D.build(cfg)
    state = D.init_train_state(model, cfg.model, jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    state = state.replace(best=state.best.replace(norm=D.Normalizer(
        *(jnp.asarray(rng.uniform(0.5, 1.5, x.shape), jnp.float32) for x in jax.tree.leaves(state.best.norm)))))
    buf = B.empty(cfg.buffer.capacity, cfg.episode_steps, 18, 12)
    buf = B.add_episode(buf, jnp.asarray(rng.normal(size=(cfg.episode_steps + 1, 18)), jnp.float32),
                        jnp.asarray(rng.normal(size=(cfg.episode_steps, 12)), jnp.float32), 37)
    directory = tmp_path_factory.mktemp("ckpt") / "run"
    C.save_model(directory, 7, cfg, state, buf, {"episodes": 1, "env_steps": 37})
    hist = jnp.asarray(rng.normal(size=(4, 18)), jnp.float32)
    action = jnp.asarray(rng.normal(size=12), jnp.float32)
    pred = np.asarray(model.delta(state.best, hist, action))
    return directory, cfg, state, buf, hist, action, pred


def test_round_trip_in_a_fresh_process(saved, tmp_path):
    directory, cfg, state, buf, hist, action, pred = saved
    np.save(tmp_path / "hist.npy", np.asarray(hist))
    np.save(tmp_path / "action.npy", np.asarray(action))
    script = f"""
import numpy as np, jax.numpy as jnp
from mjx_mbrl import checkpoint as C
cfg, model, tree, meta = C.load_model({str(directory)!r})
h = jnp.asarray(np.load({str(tmp_path / 'hist.npy')!r})); a = jnp.asarray(np.load({str(tmp_path / 'action.npy')!r}))
np.save({str(tmp_path / 'pred.npy')!r}, np.asarray(model.delta(tree['train'].best, h, a)))
print(meta['counters']['env_steps'], int(tree['buffer'].length[0]), int(tree['buffer'].count), cfg.model.hidden)
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[:3] == ["37", "37", "1"]
    np.testing.assert_array_equal(np.load(tmp_path / "pred.npy"), pred)


def test_round_trip_restores_every_array(saved):
    directory, cfg, state, buf, *_ = saved
    _, _, tree, _ = C.load_model(directory)
    for a, b in zip(jax.tree.leaves({"train": state, "buffer": buf}), jax.tree.leaves(tree)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_wrong_shape_is_refused_in_one_line(saved):
    directory, cfg, *_ = saved
    other = cfg.replace(model=ModelConfig(**{**cfg.model.__dict__, "hidden": (8,)}))
    with pytest.raises(C.CheckpointError) as e:
        C.load_model(directory, cfg=other)
    msg = str(e.value)
    assert "\n" not in msg and "Dense_0" in msg and "(32" in msg and "model.hidden" in msg


def test_damaged_checkpoint_is_refused_in_one_line(saved, tmp_path):
    import shutil

    directory = saved[0]
    copy = tmp_path / "damaged"
    shutil.copytree(directory, copy)
    for f in (copy / "7" / "state").rglob("*"):
        if f.is_file() and f.stat().st_size > 0 and "/d/" in str(f):
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(C.CheckpointError) as e:
        C.load_model(copy)
    assert "\n" not in str(e.value) and "corrupt" in str(e.value)
    with pytest.raises(C.CheckpointError, match="no checkpoint directory"):
        C.load_model(tmp_path / "nothing")
