"""The MJX robot: standing (against C MuJoCo), the TG gait, loop closure, vmapping, bad inputs."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from conftest import STAND_STEPS
from mjx_mbrl.sim import legs, tg
from mjx_mbrl.core.obs import MOTORS, PHASES, RPY
from mjx_mbrl.core.rollout import rollout
from mjx_mbrl.sim.robot import Robot


@pytest.fixture(scope="module")
def state0(robot):
    return jax.jit(lambda k: robot.reset(k, True))(jax.random.PRNGKey(0))


@pytest.fixture(scope="module")
def stand(robot, run_robot, state0):
    return [np.asarray(x) for x in run_robot(state0, jnp.zeros((STAND_STEPS, 12)))]


@pytest.fixture(scope="module")
def gait(robot, run_robot, state0, cfg):
    actions = jnp.tile(tg.nominal_action(cfg.tg), (STAND_STEPS, 1))
    return [np.asarray(x) for x in run_robot(state0, actions)]


def _c_mujoco_stand(robot, qpos0, phase0, qpos):
    """The same model, initial state and (constant) targets in C MuJoCo, float64, against `qpos`
    (STAND_STEPS, nq): 2 mm on the base position, 0.005 on the quaternion, 0.03 rad on the motors
    (float32 vs float64; the largest gap is in the first landing transient)."""
    m = robot.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(qpos0, np.float64)
    d.ctrl[:] = np.asarray(robot.motor_targets(phase0, jnp.zeros(12), True), np.float64)
    ref = []
    for _ in range(STAND_STEPS):
        for _ in range(robot.substeps):
            mujoco.mj_step(m, d)
        ref.append(d.qpos.copy())
    ref = np.array(ref)
    np.testing.assert_allclose(qpos[:, :3], ref[:, :3], atol=2e-3)
    np.testing.assert_allclose(qpos[:, 3:7], ref[:, 3:7], atol=5e-3)
    motors = np.asarray(robot.motor_qpos)
    np.testing.assert_allclose(qpos[:, motors], ref[:, motors], atol=3e-2)


def test_stands_for_5s_and_matches_c_mujoco(robot, state0, stand):
    qpos, obs, done, nan, _, _ = stand
    assert not done.any() and not nan.any()
    assert 0.17 < qpos[:, 2].min() and qpos[:, 2].max() < 0.21  # hips ~0.19 m up on straight-ish legs
    assert np.abs(obs[:, RPY][:, :2]).max() < 0.05
    _c_mujoco_stand(robot, state0.data.qpos, state0.phase, qpos)


def test_warp_physics_stands_like_c_mujoco(cfg):
    """sim.impl=warp (MuJoCo Warp; skipped where warp-lang is not installed): two vmapped robots
    stand as C MuJoCo does, within the MJX tolerances above."""
    pytest.importorskip("warp")
    c = cfg.override(["sim.impl=warp"]).validate()
    robot = Robot(c.robot, c.tg, c.sim, worlds=2)
    s0 = jax.jit(jax.vmap(lambda k: robot.reset(k, True)))(jax.random.split(jax.random.PRNGKey(0), 2))
    qpos, done = jax.jit(lambda s, a: rollout(jax.vmap(robot.step), s, a, lambda s, a: (s.data.qpos, s.done))[1])(
        s0, jnp.zeros((STAND_STEPS, 2, 12)))
    assert not np.asarray(done).any()
    for i in range(2):
        _c_mujoco_stand(robot, s0.data.qpos[i], s0.phase[i], np.asarray(qpos[:, i]))


def test_warp_without_warp_lang_is_one_line(monkeypatch, tmp_path, capsys):
    """Where warp-lang is missing (CPU CI), sim.impl=warp is refused in one line before any work."""
    import importlib.util

    from mjx_mbrl.cli import main as cli

    find = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "warp" else find(name, *a))
    assert cli.main(["train", "--preset", "smoke", "--set", "sim.impl=warp", "--out", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "warp-lang" in err, err
    assert not (tmp_path / "w").exists()


@pytest.mark.parametrize("backend, warp, rough, worlds, want", [
    ("cpu", True, False, 4, "jax"),  # this suite's machines: the JAX path
    ("gpu", True, False, 4, "warp"),  # a learning run on a GPU with warp-lang
    ("gpu", False, False, 4, "jax"),  # warp-lang missing: no refusal, the JAX path
    ("gpu", True, True, 4, "jax"),  # the rough robot: JAX only
    ("gpu", True, False, None, "jax"),  # a caller that does not size Warp's contact buffer
])
def test_auto_physics_takes_warp_only_where_it_can_run(monkeypatch, cfg, backend, warp, rough, worlds, want):
    """sim.impl=auto (the default) picks MuJoCo Warp on a GPU where warp-lang is installed, for the
    ideal robot of a caller that sizes its batch, and MJX's JAX path everywhere else; an explicit
    sim.impl is taken as it is."""
    import importlib.util

    from mjx_mbrl.sim import robot as R

    find = importlib.util.find_spec
    monkeypatch.setattr(R.jax, "default_backend", lambda: backend)
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: (object() if warp else None) if name == "warp"
                        else find(name, *a))
    sim = cfg.override(["sim.noise_vel=0.1"] if rough else []).sim
    assert sim.impl == "auto"
    assert R.physics_impl(sim, worlds) == want
    assert R.physics_impl(sim.__class__(impl="jax"), worlds) == "jax"


def test_loop_stays_closed_during_tg_rollout(gait):
    _, _, done, _, residual, _ = gait
    three_s = 500
    assert not done[:three_s].any()
    assert residual[:three_s].max() < 1e-3


def test_tg_alone_steps_in_place(robot, cfg, state0, gait):
    """Paper Fig. 3b: with zero residuals and the nominal rate every leg alternates lift and stance."""
    qpos, obs, _, _, _, toe_z = gait
    phase_before = np.concatenate([np.asarray(state0.phase)[None], obs[:-1, PHASES]])
    settle = 100  # skip the first 0.6 s
    ps = cfg.tg.stance_phase
    lift_mid = (phase_before > ps + 0.3 * (2 * np.pi - ps)) & (phase_before < ps + 0.7 * (2 * np.pi - ps))
    stance_mid = (phase_before > 0.3 * ps) & (phase_before < 0.7 * ps)
    clearance = toe_z - robot.toe_radius
    for i in range(4):
        assert clearance[settle:, i][lift_mid[settle:, i]].min() > 0.005  # toe off the floor
        assert clearance[settle:, i][stance_mid[settle:, i]].max() < 0.001  # toe on the floor
    # the joints follow the TG: measured extension correlates with the command
    commanded = np.asarray(tg.extension(jnp.asarray(phase_before), cfg.tg))
    measured = np.asarray(legs.motor_to_leg(jnp.asarray(obs[:, MOTORS]))[1])
    for i in range(4):
        assert np.corrcoef(commanded[settle:, i], measured[settle:, i])[0, 1] > 0.8
    # in place: the base stays within 0.2 m of where it started over 3 s
    assert np.linalg.norm(qpos[500, :2] - qpos[0, :2]) < 0.2


@pytest.fixture(scope="module")
def vstep(robot):
    return jax.jit(jax.vmap(robot.step))


@pytest.mark.equality
def test_vmapped_seeds_draw_their_own_resets_and_step_as_alone(robot, vstep, cfg):
    """Each seed's reset is its own draw inside the configured ranges (yaw within init_yaw, TG
    phases within init_phase of the initial ones, motors within init_motor of the pose, the base
    at most init_drop above its lowest draw); a vmapped step of 4 seeds is each seed's unbatched
    step (the batch mixes nothing)."""
    rc = cfg.robot
    states = jax.jit(jax.vmap(lambda k: robot.reset(k, True)))(jax.random.split(jax.random.PRNGKey(3), 4))
    obs0 = np.asarray(states.obs)
    assert len({float(y) for y in obs0[:, 5]}) == 4 and np.all(np.abs(obs0[:, 5]) <= rc.init_yaw + 1e-6)
    dphase = np.mod(obs0[:, 14:18] - np.asarray(tg.initial_phase(cfg.tg)) + np.pi, 2 * np.pi) - np.pi
    assert np.all(np.abs(dphase) <= rc.init_phase + 1e-6) and len({tuple(d) for d in dphase}) == 4
    pose = np.asarray(jax.vmap(lambda p: legs.leg_to_motor(*tg.leg_command(p, jnp.zeros(12), rc, cfg.tg, True)))(
        jnp.asarray(obs0[:, 14:18])))
    assert np.all(np.abs(obs0[:, 6:14] - pose) <= rc.init_motor + 1e-4)
    z = np.asarray(states.data.qpos[:, 2])
    assert z.max() - z.min() <= rc.init_drop + 1e-3
    actions = jnp.tile(tg.nominal_action(cfg.tg), (4, 1))
    s1 = vstep(states, actions)
    for i in range(4):  # seed i among copies of itself: the same step as among the other seeds
        alone = vstep(_batch(jax.tree.map(lambda x: x[i], states), 4), actions)
        np.testing.assert_allclose(np.asarray(alone.obs), np.broadcast_to(np.asarray(s1.obs[i]), (4, 18)), atol=1e-5)
    obs1 = np.asarray(s1.obs)
    assert np.isfinite(obs1).all() and not np.asarray(s1.done).any()
    np.testing.assert_array_equal(np.asarray(s1.t), 1)
    np.testing.assert_array_equal(np.asarray(s1.history[:, -1]), obs1)
    np.testing.assert_array_equal(np.asarray(s1.history[:, -2]), obs0)


def _batch(state, n):
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), state)


def test_huge_action_is_clipped(robot, vstep, state0):
    low, high = robot.action_low, robot.action_high
    huge = jnp.stack([jnp.full(12, 1e9), jnp.full(12, -1e9), high, low])
    out = vstep(_batch(state0, 4), huge)
    same = lambda i, j: jax.tree.map(lambda x: np.testing.assert_array_equal(x[i], x[j]), out)
    same(0, 2)
    same(1, 3)
    assert np.isfinite(np.asarray(out.obs)).all() and not np.asarray(out.nan).any()


def test_nan_is_flagged_not_propagated(robot, vstep, state0, cfg):
    nominal = tg.nominal_action(cfg.tg)
    bad_state = state0.replace(data=state0.data.replace(qvel=state0.data.qvel.at[0].set(jnp.nan)))
    # a batch of 4, as the other tests step: the same compiled step (a batch of 3 compiled another)
    states = jax.tree.map(lambda a, b: jnp.stack([a, b, a, a]), state0, bad_state)
    actions = jnp.stack([nominal.at[3].set(jnp.nan), nominal, nominal, nominal])
    out = vstep(states, actions)
    np.testing.assert_array_equal(np.asarray(out.nan), [True, True, False, False])
    np.testing.assert_array_equal(np.asarray(out.done), [True, True, False, False])
    # the NaN action left the physics at its last finite state
    np.testing.assert_array_equal(np.asarray(out.data.qpos[0]), np.asarray(state0.data.qpos))
    assert np.isfinite(np.asarray(out.obs[0])).all()
    # done states do not change any more
    again = vstep(out, actions.at[0].set(nominal))
    jax.tree.map(lambda a, b: np.testing.assert_array_equal(a[:2], b[:2]), again, out)


def test_rpy_and_heading_velocity(robot, state0):
    rng = np.random.default_rng(0)
    observe = jax.jit(robot.observe)
    for _ in range(5):
        roll, pitch, yaw = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)
        quat = np.zeros(4)
        mujoco.mju_euler2Quat(quat, np.array([yaw, pitch, roll]), "zyx")  # intrinsic z, y', x'' (lowercase)
        v = 0.7
        qvel = np.zeros(robot.mj_model.nv)
        qvel[0:3] = [v * np.cos(yaw), v * np.sin(yaw), 0.1]  # world frame, along the heading
        data = state0.data.replace(qpos=state0.data.qpos.at[3:7].set(quat), qvel=jnp.asarray(qvel))
        obs = np.asarray(observe(data, state0.phase))
        np.testing.assert_allclose(obs[RPY], [roll, pitch, yaw], atol=1e-5)
        np.testing.assert_allclose(obs[0:3], [v, 0.0, 0.1], atol=1e-5)
