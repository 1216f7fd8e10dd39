"""PyBullet's Minitaur behind the project's interface (hostenv.PyBulletMinitaur): the leg-model
mapping against PyBullet's own ConvertFromLegModel and kinematics, the observation layout, a stand,
and open-loop trots that move both simulators the same way."""

import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

import jax.numpy as jnp  # noqa: E402

from mjx_mbrl.sim import legs, tg  # noqa: E402
from mjx_mbrl.core import obs as O  # noqa: E402
from mjx_mbrl.core.config import Config, SimConfig  # noqa: E402
from mjx_mbrl.robots import hostenv  # noqa: E402


@pytest.fixture(scope="module")
def env():
    e = hostenv.PyBulletMinitaur(Config.paper().validate())
    yield e
    e.close()


def test_leg_model_mapping_inverts_convert_from_leg_model(env):
    rng = np.random.default_rng(0)
    swing, ext = rng.uniform(-0.5, 0.5, 4), rng.uniform(0.2, 1.5, 4)
    motors = env.minitaur.ConvertFromLegModel(hostenv.to_pybullet_leg_model(swing, ext))
    s, e = hostenv.from_pybullet_motors(motors)
    np.testing.assert_allclose(s, swing, atol=1e-9)
    np.testing.assert_allclose(e, ext, atol=1e-9)


def test_swing_and_extension_move_pybullets_toe_as_ours(env):
    """On the rack (base held), a commanded (swing, extension): PyBullet's toe (the meeting point of
    its two equal 0.2 m lower links) sits where our five-bar puts the ankle (the meeting point of our
    two equal short lower links): at the angle (pi/4) swing from the vertical within 0.5 deg, at a
    distance from the hip within 3 % (the URDF's upper links are about 3 mm longer than the MJCF's
    0.112 m). Our toe proper lies further along the long link, leaning forward of the ankle."""
    c, m = env.client, env.minitaur
    m.Reset(reload_urdf=False)
    base = c.getBasePositionAndOrientation(m.quadruped)
    for swing, ext in ((0.3, 0.5), (-0.3, 0.5), (0.0, 0.3), (0.0, 1.0), (0.2, 1.2)):
        for _ in range(1500):
            c.resetBasePositionAndOrientation(m.quadruped, [0, 0, 0.5], base[1])  # held in the air
            c.resetBaseVelocity(m.quadruped, [0, 0, 0], [0, 0, 0])
            m.ApplyAction(m.ConvertFromLegModel(hostenv.to_pybullet_leg_model(np.full(4, swing), np.full(4, ext))))
            c.stepSimulation()
        hip = np.array(c.getLinkState(m.quadruped, 1, computeForwardKinematics=True)[4])  # front-left motor
        tips = []
        for link in (3, 6):  # the front-left leg's two lower links (PyBullet's FOOT_LINK_ID)
            st = c.getLinkState(m.quadruped, link, computeForwardKinematics=True)
            tips.append(np.array(st[4]) + np.array(c.getMatrixFromQuaternion(st[5])).reshape(3, 3) @ [0, 0, 0.2])
        d = 0.5 * (tips[0] + tips[1]) - hip
        motors = legs.leg_to_motor(jnp.full((1, 4), swing), jnp.full((1, 4), ext))[0, :2]
        _, _, ankle, toe = (np.asarray(x, np.float64) for x in legs.five_bar(*motors))
        pb_angle, our_angle = math.atan2(d[0], -d[2]), math.atan2(ankle[0], -ankle[1])
        assert abs(pb_angle - math.pi / 4 * swing) < math.radians(0.5), (swing, ext, pb_angle)
        assert abs(our_angle - pb_angle) < math.radians(0.5), (swing, ext, our_angle, pb_angle)
        assert math.hypot(d[0], d[2]) == pytest.approx(math.hypot(*ankle), rel=0.03)
        assert math.atan2(toe[0], -toe[1]) > our_angle


def test_observation_layout_after_reset_and_a_stand(env):
    cfg = env.cfg
    obs, _ = env.reset(seed=0)
    assert obs.shape == (O.DIM,)
    np.testing.assert_allclose(obs[O.PHASES], np.asarray(tg.initial_phase(cfg.tg)), atol=1e-6)
    assert np.abs(obs[O.VEL]).max() < 0.05 and np.abs(obs[3:5]).max() < 0.05
    swing, ext = tg.leg_command(jnp.asarray(obs[O.PHASES]), jnp.zeros(12), cfg.robot, cfg.tg, True)
    command = np.asarray(legs.leg_to_motor(swing, ext))
    c, q = env.client, env.minitaur.quadruped
    z0 = c.getBasePositionAndOrientation(q)[0][2]
    stand = np.zeros(12, np.float32)  # no residuals, phases held: the start pose
    for _ in range(150):  # 0.9 s
        obs, _, fell, _, _ = env.step(stand)
        assert not fell
    z1 = c.getBasePositionAndOrientation(q)[0][2]
    assert abs(z1 - z0) < 0.01 and np.abs(obs[O.VEL][:2]).max() < 0.05
    # The motors sag under the weight by the static PD law: a quarter of the URDF's mass on each
    # vertical leg, both motors of a leg sharing F dr (virtual work), so each holds
    # tau = (M g / 8) |dr/dgamma| against PyBullet's motor gain kp V kt / R (pwm kp 1.0, 16 V,
    # kt 0.0954, 0.186 ohm), with r(gamma) PyBullet's toe distance (our ankle's, see the test above)
    # at the sagged angle (a fixed point). Legs carry unequal shares (the mass centre is not
    # centred), hence 0.015 rad per motor.
    mass = sum(c.getDynamicsInfo(q, j)[0] for j in range(-1, c.getNumJoints(q)))
    r = lambda g: float(np.hypot(*np.asarray(legs.five_bar(jnp.float32(g), jnp.float32(g))[2], np.float64)))
    motor = SimConfig()  # PyBullet's motor constants (test_realism checks them against its motor.py)
    gain = 1.0 * motor.voltage * motor.torque_constant / motor.resistance  # pwm kp 1.0 (hostenv)
    sag = 0.0
    for _ in range(20):
        g = command[0] + sag
        sag = mass * 9.81 / 8 * abs(r(g + 1e-3) - r(g - 1e-3)) / 2e-3 / gain
    assert np.ptp(command) < 1e-6 and 0.05 < sag < 0.15
    np.testing.assert_allclose(obs[O.MOTORS] - command, sag, atol=0.015)


@pytest.mark.parametrize("offset, sign", [(math.pi / 2, 1.0), (3 * math.pi / 2, -1.0)])
def test_open_loop_trots_move_both_simulators_the_same_way(env, robot_env, offset, sign):
    """The TG trot with swing residuals 0.25 sin(phase + offset): walks forward for pi/2 and
    backward for 3 pi/2 in PyBullet and in MJX alike (the mapping's swing sign and phase)."""
    speeds = []
    for e in (env, robot_env):
        obs, _ = e.reset(seed=0)
        v = []
        for t in range(250):
            a = np.asarray(tg.nominal_action(e.cfg.tg)).copy()
            a[0:4] = 0.25 * np.sin(obs[O.PHASES] + offset)
            obs, _, fell, _, _ = e.step(a)
            assert not fell
            v.append(obs[0])
        speeds.append(float(np.mean(v[100:])))
    assert all(sign * s > 0.08 for s in speeds), speeds


@pytest.fixture(scope="module")
def robot_env():
    return hostenv.MjxMinitaur(Config.paper().validate())


def test_pybullet_missing_is_one_line(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if "pybullet" in name else real(name, *a))
    monkeypatch.delitem(__import__("sys").modules, "_mjx_mbrl_pybullet.minitaur", raising=False)
    with pytest.raises(ImportError, match=r"pip install 'mjx_mbrl\[pybullet\]'"):
        hostenv._pybullet_minitaur_module()


def test_reward_and_fall_from_pybullets_own_state(env):
    """The reward of a step is the forward task's (paper Eq. 5) on PyBullet's own base state (its
    velocity turned into the heading frame, its Euler angles), written out here in float64; a base
    tilted past fall_angle ends the episode, a standing one does not."""
    cfg, c, q = env.cfg, env.client, env.minitaur.quadruped
    obs, _ = env.reset(seed=0)
    for k in range(1, 31):
        obs, reward, fell, _, _ = env.step(np.asarray(tg.nominal_action(cfg.tg)))
        assert not fell
    pos, quat = c.getBasePositionAndOrientation(q)
    roll, pitch, yaw = c.getEulerFromQuaternion(quat)
    vx, vy, _ = c.getBaseVelocity(q)[0]
    v = math.cos(yaw) * vx + math.sin(yaw) * vy
    t = 30 * cfg.robot.control_dt
    v_des = cfg.task.top_speed * min(t / cfg.task.ramp_time, 1.0)
    assert reward == pytest.approx(-abs(v - v_des) - 0.001 * abs(yaw) - 0.01 * (roll**2 + pitch**2), abs=2e-5)
    for tilt in ((1.0, 0.0), (0.0, -1.0)):  # roll, then pitch, past 0.8 rad
        c.resetBasePositionAndOrientation(q, pos, c.getQuaternionFromEuler((*tilt, yaw)))
        assert env.step(np.asarray(tg.nominal_action(cfg.tg)))[2], tilt
