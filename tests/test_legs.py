"""Leg model and five-bar kinematics against C MuJoCo and the Raibert-controller formula."""

import math

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_mbrl.sim import legs

L1, L2, L3 = 0.112, 0.199, 0.2315
GRID = [(s, e) for s in np.linspace(-0.6, 0.6, 7) for e in np.linspace(-0.5, 1.5, 7)]


def raibert_toe(theta_a, theta_b):
    """Toe (x, z) from the PyBullet Raibert utilities' formula, written independently of legs.py.

    Its `ext` is the upper links' angle from the upward vertical (pi - half-opening) and its
    swing rotates the symmetric leg; both follow from the two motor angles."""
    ext = math.pi - 0.5 * (theta_a + theta_b)
    sw = 0.5 * (theta_a - theta_b)
    alpha = math.asin(L1 * math.sin(ext) / L2)
    x = L3 * math.sin(alpha + sw) - L1 * math.sin(ext + sw)
    y = L3 * math.cos(alpha + sw) - L1 * math.cos(ext + sw)
    return np.array([x, -y])


def test_leg_model_round_trip_and_pybullet_form():
    s = jnp.asarray(np.random.default_rng(0).uniform(-0.6, 0.6, (50, 4)))
    e = jnp.asarray(np.random.default_rng(1).uniform(-0.5, 1.5, (50, 4)))
    motors = legs.leg_to_motor(s, e)
    s2, e2 = legs.motor_to_leg(motors)
    np.testing.assert_allclose(s2, s, atol=1e-5)
    np.testing.assert_allclose(e2, e, atol=1e-5)
    # PyBullet ConvertFromLegModel form: pi - (pi/4)(e + 1.5) +- (pi/4) s, alternating per motor.
    expect_a = math.pi - math.pi / 4 * (np.asarray(e) + 1.5) + math.pi / 4 * np.asarray(s)
    expect_b = math.pi - math.pi / 4 * (np.asarray(e) + 1.5) - math.pi / 4 * np.asarray(s)
    np.testing.assert_allclose(motors[:, 0::2], expect_a, atol=1e-5)
    np.testing.assert_allclose(motors[:, 1::2], expect_b, atol=1e-5)


def _solve_loop(m, d, leg, theta_a, theta_b, iters=30):
    """Close one leg's loop in C MuJoCo: Gauss-Newton on the knee angles using MuJoCo's own
    connect anchors and point Jacobians (no use of legs.py)."""
    ja, jb = m.joint(f"motor_a_{leg}"), m.joint(f"motor_b_{leg}")
    ka, kb = m.joint(f"knee_a_{leg}"), m.joint(f"knee_b_{leg}")
    ba, bb = m.body(f"lower_a_{leg}").id, m.body(f"lower_b_{leg}").id
    eq = m.equality(f"loop_{leg}").id
    cols = [m.jnt_dofadr[ka.id], m.jnt_dofadr[kb.id]]
    # Continuation from the nominal (closed) pose keeps Newton on the physical branch.
    start_a, start_b = d.qpos[m.jnt_qposadr[ja.id]], d.qpos[m.jnt_qposadr[jb.id]]
    for lam in np.linspace(0, 1, 11)[1:]:
        d.qpos[m.jnt_qposadr[ja.id]] = start_a + lam * (theta_a - start_a)
        d.qpos[m.jnt_qposadr[jb.id]] = start_b + lam * (theta_b - start_b)
        for _ in range(iters):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            pa = d.xpos[ba] + d.xmat[ba].reshape(3, 3) @ m.eq_data[eq, 0:3]
            pb = d.xpos[bb] + d.xmat[bb].reshape(3, 3) @ m.eq_data[eq, 3:6]
            jac_a, jac_b = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, jac_a, None, pa, ba)
            mujoco.mj_jac(m, d, jac_b, None, pb, bb)
            r = pa - pb
            if np.linalg.norm(r) < 1e-10:
                break
            dq = -np.linalg.lstsq((jac_a - jac_b)[:, cols], r, rcond=None)[0]
            d.qpos[m.jnt_qposadr[ka.id]] += dq[0]
            d.qpos[m.jnt_qposadr[kb.id]] += dq[1]
    mujoco.mj_kinematics(m, d)
    return np.linalg.norm(r)


@pytest.mark.parametrize("leg_index", [0, 3])
def test_five_bar_toe_matches_mujoco(robot, leg_index):
    m = robot.mj_model
    leg = legs.LEGS[leg_index]
    hip = m.body_pos[m.body(f"upper_a_{leg}").id]
    base = m.body("base").id
    worst = worst_knee = 0.0
    for s, e in GRID:
        d = mujoco.MjData(m)
        motors = np.asarray(legs.leg_to_motor(jnp.full(4, s), jnp.full(4, e)))
        ta, tb = float(motors[2 * leg_index]), float(motors[2 * leg_index + 1])
        assert _solve_loop(m, d, leg, ta, tb) < 1e-8
        toe_mj = d.site(f"toe_{leg}").xpos - d.xpos[base] - hip  # base frame = world at qpos0
        assert abs(toe_mj[1]) < 1e-9  # planar leg
        toe_mj = toe_mj[[0, 2]]
        worst = max(worst, np.abs(toe_mj - raibert_toe(ta, tb)).max())
        worst = max(worst, np.abs(toe_mj - np.asarray(legs.five_bar(ta, tb)[3])).max())
        qa, qb = legs.knee_angles(ta, tb)
        knees = d.qpos[[m.jnt_qposadr[m.joint(f"knee_{ab}_{leg}").id] for ab in "ab"]]
        worst_knee = max(worst_knee, np.abs(knees - np.array([qa, qb])).max())
    assert worst < 1e-3, f"toe error {worst * 1000:.3f} mm"
    assert worst_knee < 1e-4
