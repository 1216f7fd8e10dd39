"""Checkpoints, on what `train` writes: a fresh process rebuilds the models through the public
loader (`runner.load_run`, what the commands use) and predicts what the run's own arrays predict;
wrong shapes are refused in one line (damage: test_faults.py)."""

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.model import buffer as B
from mjx_mbrl.io import checkpoint as C
from mjx_mbrl.model import network
from mjx_mbrl.run import runner
from mjx_mbrl.core.config import ModelConfig

ROOT = Path(__file__).resolve().parent.parent


def test_round_trip_in_a_fresh_process(smoke_run, tmp_path):
    """The README's example, in a fresh process, on the smoke run: seed 1's model predicts, for the
    first window of its own buffer, what the same arrays predict here."""
    out, rows = smoke_run
    cfg, rs, meta = runner.load_run(out)
    h, a, _, _ = B.transitions(jax.tree.map(lambda x: x[1], rs.buffer), cfg.robot.history, jnp.ones(cfg.buffer.capacity, bool))
    params = jax.tree.map(lambda x: x[1], rs.train.best)
    pred = np.asarray(network.build(cfg).delta(params, h[0], a[0]))
    np.save(tmp_path / "hist.npy", np.asarray(h[0]))
    np.save(tmp_path / "action.npy", np.asarray(a[0]))
    script = f"""
import jax, numpy as np
from mjx_mbrl.model import network
from mjx_mbrl.run import runner
cfg, state, meta = runner.load_run({str(out)!r})
model = network.build(cfg)
params = jax.tree.map(lambda x: x[1], state.train.best)   # seed 1: weights + normaliser
history, action = np.load({str(tmp_path / 'hist.npy')!r}), np.load({str(tmp_path / 'action.npy')!r})
np.save({str(tmp_path / 'pred.npy')!r}, np.asarray(model.delta(params, history, action)))
print(meta.runs, len(meta.rows), int(state.env_steps[1]))
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    last = max(r["env_steps"] for r in rows if r["seed"] == 1)
    assert r.stdout.split() == ["2", str(len(rows)), str(last)]
    np.testing.assert_array_equal(np.load(tmp_path / "pred.npy"), pred)


def test_save_and_restore_every_array(tmp_path, cfg):
    rng = np.random.default_rng(0)
    tree = {"a": jnp.asarray(rng.normal(size=(3, 5)), jnp.float32), "b": {"c": jnp.arange(7, dtype=jnp.int32)},
            "d": jnp.asarray(rng.uniform(size=4) > 0.5)}
    C.save(tmp_path / "c", 3, tree, cfg, C.RunMeta("model", 3, extra={"note": "x"}))
    step, saved_cfg, meta = C.load_meta(tmp_path / "c")
    assert step == 3 and saved_cfg == cfg and meta == C.RunMeta("model", 3, extra={"note": "x"})
    back = C.restore(tmp_path / "c", jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tree))
    for x, y in zip(jax.tree.leaves(tree), jax.tree.leaves(back)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_sliced_arrays_write_each_episode_once(tmp_path, cfg, monkeypatch):
    """A buffer-like array saved with `sliced`: step 2, with one slot changed since step 1, adds
    exactly one slice file (the files are the distinct slots over both steps, counted with numpy);
    each step restores to its own arrays exactly, its shape refusal still names the array, and the
    step itself no longer holds the buffer's bytes; a truncated slice fails the step naming it and
    is set aside, so that the next save writes it again."""
    rng = np.random.default_rng(1)
    obs = np.zeros((2, 5, 300, 6), np.float32)
    obs[:, :2] = rng.normal(size=(2, 2, 300, 6))
    t1 = {"buffer": {"obs": jnp.asarray(obs)}, "w": jnp.asarray(rng.normal(size=(2, 3)), jnp.float32)}
    obs2 = obs.copy()
    obs2[:, 2] = rng.normal(size=(2, 300, 6))
    t2 = {"buffer": {"obs": jnp.asarray(obs2)}, "w": t1["w"] + 1}
    d = tmp_path / "c"
    C.save(d, 1, t1, cfg, sliced=("buffer.obs",))
    assert len(list((d / C.SLICES).iterdir())) == 3  # slots 0, 1 and the empty ones
    C.save(d, 2, t2, cfg, sliced=("buffer.obs",))
    distinct = {o[:, j].tobytes() for o in (obs, obs2) for j in range(5)}
    assert len(list((d / C.SLICES).iterdir())) == len(distinct) == 4
    assert sum(f.stat().st_size for f in (d / "2").rglob("*") if f.is_file()) < obs.nbytes / 2
    template = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), t1)
    for step, tree in ((1, t1), (2, t2)):
        back = C.restore(d, template, step)
        for x, y in zip(jax.tree.leaves(tree), jax.tree.leaves(back)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # a truncated slice that only step 2 names: step 2 is Damaged, the file set aside, step 1 intact;
    # saving the same arrays again writes it anew
    (only2,) = set(C.checksums(d, 2)["slices"]["buffer.obs"]["slices"]) - set(C.checksums(d, 1)["slices"]["buffer.obs"]["slices"])
    f = d / C.SLICES / f"{only2}.npy"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(C.Damaged, match="buffer.obs"):
        C.restore(d, template, 2)
    assert not f.exists() and (tmp_path / "c-damaged" / C.SLICES / f.name).exists()
    C.restore(d, template, 1)
    # a full disk while that slice is written again: the save fails, no partial file, no step 3
    def full(f, arr):
        f.write(b"partial")
        raise OSError(28, "No space left on device")
    with monkeypatch.context() as m:
        m.setattr(np, "save", full)
        with pytest.raises(OSError, match="No space"):
            C.save(d, 3, t2, cfg, sliced=("buffer.obs",))
    assert not list((d / C.SLICES).glob(".*.tmp")) and C.steps(d) == [1, 2]
    C.save(d, 3, t2, cfg, sliced=("buffer.obs",))
    np.testing.assert_array_equal(np.asarray(C.restore(d, template, 3)["buffer"]["obs"]), obs2)
    wrong = {**template, "buffer": {"obs": jax.ShapeDtypeStruct((2, 6, 300, 6), jnp.float32)}}
    with pytest.raises(C.CheckpointError, match=r"buffer.obs has shape \(2, 5, 300, 6\)"):
        C.restore(d, wrong, 2)


def test_wrong_shape_is_refused_in_one_line(smoke_run):
    out = smoke_run[0]
    cfg, _, meta = runner.load_run(out)
    other = cfg.replace(model=ModelConfig(**{**cfg.model.__dict__, "hidden": (8,)}))
    with pytest.raises(C.CheckpointError) as e:
        C.restore(out / "checkpoints", runner.Runner(other, meta.runs).template(), None, other)
    msg = str(e.value)
    assert "\n" not in msg and "Dense_0" in msg and "(32" in msg and "model.hidden" in msg
