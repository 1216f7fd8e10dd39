"""The MJCF: masses, inertias, actuators, ranges and contacts as specified."""

import math

import mujoco
import numpy as np

from mjx_mbrl.sim import legs


def test_masses(robot):
    m = robot.mj_model
    assert math.isclose(m.body_mass.sum(), 6.0, abs_tol=1e-9)
    assert math.isclose(m.body_mass[m.body("base").id], 3.2, abs_tol=1e-9)  # chassis + 2 side pieces
    for n in legs.LEGS:
        assert math.isclose(m.body_mass[m.body(f"upper_a_{n}").id], 0.30, abs_tol=1e-9)  # motor + link
        assert math.isclose(m.body_mass[m.body(f"lower_b_{n}").id], 0.05, abs_tol=1e-9)


def _inertia_about(m, body, axis, point):
    """Body inertia (MuJoCo's, from its geoms) about a line through `point` along `axis` (body frame)."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[body])
    rot = rot.reshape(3, 3)
    tensor = rot @ np.diag(m.body_inertia[body]) @ rot.T
    r = m.body_ipos[body] - point
    r_perp = r - axis * (r @ axis)
    return axis @ tensor @ axis + m.body_mass[body] * (r_perp @ r_perp)


def test_inertias_from_geometry(robot):
    m = robot.mj_model
    y = np.array([0.0, 1.0, 0.0])
    # Upper link about its motor axis: the motor can (a solid cylinder on the axis, m r^2 / 2) plus
    # the link as a thin rod from the axis (m l^2 / 3); the capsule's end caps add a few percent.
    expected = 0.25 * 0.0434**2 / 2 + 0.05 * 0.112**2 / 3
    got = _inertia_about(m, m.body("upper_a_fl").id, y, np.zeros(3))
    np.testing.assert_allclose(got, expected, rtol=0.05)
    # Base about its own x axis: the 3 kg chassis box plus two 0.1 kg plates 0.1 m to the sides.
    box = 3.0 / 12 * (0.14**2 + 0.07**2)
    plates = 2 * (0.1 / 12 * (0.01**2 + 0.07**2) + 0.1 * 0.1**2)
    got = _inertia_about(m, m.body("base").id, np.array([1.0, 0.0, 0.0]), np.zeros(3))
    np.testing.assert_allclose(got, box + plates, rtol=0.02)
    assert not np.any(np.isclose(m.body_inertia[1:], 1.0))  # no URDF placeholders


def test_actuators_ranges_contacts(robot):
    m = robot.mj_model
    assert m.nu == 8 and m.neq == 4 and m.nv == 22
    for i in range(m.nu):
        assert m.actuator_gainprm[i, 0] == 8.0  # kp
        np.testing.assert_allclose(m.actuator_forcerange[i], [-3.5, 3.5])
        assert m.actuator_forcelimited[i]
    motor_ids = [m.joint(f"motor_{ab}_{n}").id for n in legs.LEGS for ab in "ab"]
    assert [m.actuator_trnid[i, 0] for i in range(m.nu)] == motor_ids
    for j in motor_ids:
        assert m.jnt_limited[j]
        np.testing.assert_allclose(m.jnt_range[j], [0.05, 3.09])
    # only toe-floor contacts: no geom collides by default, and exactly four explicit pairs
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    floor = m.geom("floor").id
    toes = {m.geom(f"toe_{n}").id for n in legs.LEGS}
    assert m.npair == 4
    pairs = {frozenset((int(a), int(b))) for a, b in zip(m.pair_geom1, m.pair_geom2)}
    assert pairs == {frozenset((t, floor)) for t in toes}
    # the motor joints' nominal pose (qpos0) closes every loop
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.abs(d.efc_pos[d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY]).max() < 1e-9
