"""The rough simulator (mjx_mbrl/realism.py): delay as an exact shift, noise statistics, the motor
limits against the DC motor's analytic curve, randomized physics inside its ranges, and the rough
path with every option neutral against MuJoCo's own position actuators (the ideal robot)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_mbrl.learn import loop
from mjx_mbrl.sim import realism, tg
from mjx_mbrl.core import obs as O
from mjx_mbrl.core.config import Config, ConfigError, SimConfig
from mjx_mbrl.sim.robot import Robot

STEPS = 120
# the size-giving config: everything the tests vary is a knob of this one compile
SIZE = SimConfig(obs_delay=3, motor_model=True)


@pytest.fixture(scope="module")
def rough(cfg):
    robot = Robot(cfg.robot, cfg.tg, SIZE)
    actions = jnp.tile(tg.nominal_action(cfg.tg), (STEPS, 1))

    @jax.jit
    @jax.vmap
    def episodes(key, knobs):
        return loop.run_episode(robot, robot.reset(key, True, knobs), actions)
    return robot, episodes


def _knobs(**kw):
    neutral = SimConfig(obs_delay=SIZE.obs_delay, **{k: v for k, v in kw.items() if k != "delay"})
    knobs = realism.knobs(neutral)
    return knobs.replace(delay=jnp.int32(kw.get("delay", 0)), motor_model=jnp.asarray(kw.get("motor_model", False)))


def _stack(kns):
    return jax.tree.map(lambda *x: jnp.stack(x), *kns)


@pytest.fixture(scope="module")
def runs(rough):
    """Four settings in one vmapped compile: neutral, delay 2, noise only, randomized + motor model."""
    _, episodes = rough
    kns = [_knobs(), _knobs(delay=2), _knobs(noise_vel=0.05, noise_rpy=0.01, noise_motor=0.003),
           _knobs(friction=(0.5, 1.5), base_mass=(0.8, 1.2), base_inertia=(0.8, 1.2), motor_strength=(0.8, 1.1),
                  motor_model=True)]
    keys = jnp.stack([jax.random.PRNGKey(0)] * 4)
    return jax.device_get(episodes(keys, _stack(kns)))


def test_neutral_rough_path_matches_mujocos_position_actuators(cfg, robot, runs):
    """Torque-input model + PD computed here (no noise, no delay, no motor limit, unit ranges) vs
    the ideal robot, whose PD is MuJoCo's own position actuator: same trot to float rounding."""
    ideal = jax.jit(lambda k: loop.run_episode(robot, robot.reset(k, True, realism.knobs(SimConfig())),
                                               jnp.tile(tg.nominal_action(cfg.tg), (STEPS, 1))))(jax.random.PRNGKey(0))
    neutral = jax.tree.map(lambda x: x[0], runs)
    assert not bool(ideal.fell) and not bool(neutral.fell)
    np.testing.assert_allclose(neutral.true_obs, ideal.true_obs, atol=2e-3)
    np.testing.assert_array_equal(neutral.obs, neutral.true_obs)  # nothing added to what is seen
    assert np.abs(np.asarray(ideal.true_obs[-1, :2]) - np.asarray(ideal.true_obs[0, :2])).max() > 0.01  # it moved


def test_delay_is_an_exact_shift(runs):
    ep = jax.tree.map(lambda x: x[1], runs)
    obs, true = np.asarray(ep.obs), np.asarray(ep.true_obs)
    np.testing.assert_array_equal(obs[2:, : O.PHASES.start], true[:-2, : O.PHASES.start])
    np.testing.assert_array_equal(obs[:2, : O.PHASES.start], np.tile(true[0, : O.PHASES.start], (2, 1)))
    np.testing.assert_array_equal(obs[:, O.PHASES], true[:, O.PHASES])  # the TG's own phases are current


def test_noise_statistics(runs):
    ep = jax.tree.map(lambda x: x[2], runs)
    err = np.asarray(ep.obs, np.float64) - np.asarray(ep.true_obs, np.float64)
    n = err.shape[0]
    for sl, std in ((O.VEL, 0.05), (O.RPY, 0.01), (O.MOTORS, 0.003)):
        e = err[:, sl].reshape(-1)
        m = e.size
        assert abs(e.mean()) < 5 * std / np.sqrt(m)
        assert abs(e.std() / std - 1) < 5 / np.sqrt(2 * m)
    np.testing.assert_array_equal(err[:, O.PHASES], 0.0)
    # independent across steps: lag-1 correlation of each component ~ N(0, 1/n)
    for j in range(O.PHASES.start):
        r = np.corrcoef(err[1:, j], err[:-1, j])[0, 1]
        assert abs(r) < 5 / np.sqrt(n)


def _pybullet_motor():
    """PyBullet's own motor model (pybullet_envs/bullet/motor.py: numpy only), loaded from its file
    without importing pybullet_envs (whose __init__ needs the old gym)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("pybullet_envs")
    if spec is None:
        pytest.skip("PyBullet is not installed")
    path = Path(spec.submodule_search_locations[0]) / "bullet" / "motor.py"
    mod_spec = importlib.util.spec_from_file_location("pybullet_motor", path)
    mod = importlib.util.module_from_spec(mod_spec)
    mod_spec.loader.exec_module(mod)
    return mod


def test_motor_limits_follow_pybullets_dc_motor():
    """Against PyBullet's Minitaur motor (its constants, back-EMF and voltage clipping) at full
    command (pwm +-1) over -250..250 rad/s, its current-to-torque table made the line kt i (ours
    has no table): the torque-speed limits agree to float rounding inside the saturation, and
    the torque vanishes at PyBullet's speed limit V / kt."""
    pb = _pybullet_motor()
    c, sat = SimConfig(), 3.5
    assert (c.voltage, c.resistance, c.torque_constant) == (pb.MOTOR_VOLTAGE, pb.MOTOR_RESISTANCE, pb.MOTOR_TORQUE_CONSTANT)
    motor = pb.MotorModel(torque_control_enabled=True)
    motor._current_table, motor._torque_table = [0.0, 1e4], [0.0, 1e4 * pb.MOTOR_TORQUE_CONSTANT]
    w = np.linspace(-250, 250, 101)
    hi = np.array([motor.convert_to_torque(1.0, 0.0, x)[0] for x in w])
    lo = np.array([motor.convert_to_torque(-1.0, 0.0, x)[0] for x in w])
    low, high = realism.torque_limits(jnp.asarray(w, jnp.float32), c, sat)
    np.testing.assert_allclose(high, np.clip(hi, -sat, sat), atol=1e-4)
    np.testing.assert_allclose(low, np.clip(lo, -sat, sat), atol=1e-4)
    assert float(realism.torque_limits(jnp.float32(pb.MOTOR_SPEED_LIMIT), c, sat)[1]) == pytest.approx(0.0, abs=1e-4)
    # a demand beyond the curve gets the curve; a small one passes; without the model only the saturation
    on = realism.Motors(jnp.float32(8.0), jnp.float32(0.3), None, None, 1.0, True, sat, c)
    big = realism.motor_torque(jnp.float32(10.0), jnp.float32(0.0), jnp.float32(120.0), on)
    assert abs(float(big) - motor.convert_to_torque(1.0, 0.0, 120.0)[0]) < 1e-4
    small = realism.motor_torque(jnp.float32(0.1), jnp.float32(0.0), jnp.float32(1.0), on)
    assert abs(float(small) - (8.0 * 0.1 - 0.3)) < 1e-6
    free = realism.motor_torque(jnp.float32(10.0), jnp.float32(0.0), jnp.float32(120.0), on.replace(motor_model=False))
    assert abs(float(free) - sat) < 1e-6


def test_randomized_physics_inside_ranges_and_per_seed(rough):
    robot, _ = rough
    knobs = _knobs(friction=(0.5, 1.5), base_mass=(0.8, 1.2), base_inertia=(0.7, 1.3), motor_strength=(0.8, 1.1))
    states = jax.jit(jax.vmap(lambda k: robot.reset(k, True, knobs)))(jax.random.split(jax.random.PRNGKey(4), 64))
    ph = jax.device_get(states.rough.physics)
    for x, (lo, hi) in ((ph.friction, (0.5, 1.5)), (ph.base_mass, (0.8, 1.2)), (ph.base_inertia, (0.7, 1.3)),
                        (ph.motor_strength, (0.8, 1.1))):
        assert lo <= x.min() and x.max() <= hi
        assert x.max() - x.min() > 0.5 * (hi - lo)  # spread over the range, not one value
        assert len(np.unique(x)) == x.size
    # the episode's MuJoCo model carries them: mass of the base scaled, friction of the toe pairs
    m = realism.model_for(robot._torque_model, jax.tree.map(lambda x: x[0], states.rough.physics), robot.base_body,
                          robot._nominal)
    assert np.isclose(float(m.body_mass[robot.base_body]), float(robot.mj_model.body_mass[robot.base_body]) * ph.base_mass[0])
    np.testing.assert_allclose(m.pair_friction[:, 0], robot.mj_model.pair_friction[:, 0] * ph.friction[0], rtol=1e-6)


def _c_mujoco_episode(robot, qpos0, targets, phys, kp, kv):
    """The rough robot's episode replayed in C MuJoCo, float64: the MJCF with its position actuators
    made torque inputs, the episode's friction / base mass / base inertia multipliers written into
    the model, and at every physics step the PD torque scaled by the motor strengths and clipped to
    the 3.5 N m saturation and the DC motor's torque-speed line kt (+-V - kt w) / R."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(robot.robot_cfg.xml_path)
    m.actuator_gainprm[:, 0], m.actuator_biasprm[:] = 1.0, 0.0
    m.actuator_ctrllimited[:], m.actuator_forcelimited[:] = 0, 0
    base = m.body("base").id
    m.pair_friction[:, :2] *= float(phys.friction)
    m.body_mass[base] *= float(phys.base_mass)
    m.body_inertia[base] *= float(phys.base_inertia)
    c, sat = SimConfig(), 3.5
    kt, volt, res = c.torque_constant, c.voltage, c.resistance
    strength = np.asarray(phys.motor_strength, np.float64)
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(qpos0, np.float64)
    mq, mv = np.asarray(robot.motor_qpos), np.asarray(robot.motor_qvel)
    out = [d.qpos.copy()]
    for target in np.asarray(targets, np.float64):
        for _ in range(robot.substeps):
            w = d.qvel[mv]
            tau = strength * (kp * (target - d.qpos[mq]) - kv * w)
            low, high = (np.clip(kt * (sign * volt - kt * w) / res, -sat, sat) for sign in (-1.0, 1.0))
            d.ctrl[:] = np.clip(tau, low, high)
            mujoco.mj_step(m, d)
        out.append(d.qpos.copy())
    return np.array(out)


def test_randomized_physics_and_motor_model_episode_matches_c_mujoco(rough, runs):
    """Run 3 (friction, base mass and inertia, motor strengths drawn; motor model on) against the
    same episode in C MuJoCo, float64, with those values (above): within 1 mm on the base, 1e-3 on
    the quaternion, 0.01 rad on the motors over the 120 steps; the same replay with the MJCF's
    nominal values is further than that on each (the drawn physics are applied). In this trot the
    motors stay below the torque-speed line (a replay without it was identical, measured once), so the line
    itself is test_motor_limits_follow_pybullets_dc_motor's."""
    robot, _ = rough
    ep = jax.tree.map(lambda x: x[3], runs)
    assert not bool(ep.fell)
    knobs = _knobs(friction=(0.5, 1.5), base_mass=(0.8, 1.2), base_inertia=(0.8, 1.2), motor_strength=(0.8, 1.1),
                   motor_model=True)
    phys = jax.device_get(jax.jit(lambda k: robot.reset(k, True, knobs).rough.physics)(jax.random.PRNGKey(0)))
    kp = np.asarray(robot.mj_model.actuator_gainprm[:, 0], np.float64)
    kv = -np.asarray(robot.mj_model.actuator_biasprm[:, 2], np.float64)
    motors = np.asarray(robot.motor_qpos)
    gaps = lambda r: (np.abs(r[:, :3] - ep.qpos[:, :3]).max(), np.abs(r[:, 3:7] - ep.qpos[:, 3:7]).max(),
                      np.abs(r[:, motors] - ep.qpos[:, motors]).max())
    tolerance = np.array([1e-3, 1e-3, 1e-2])
    assert np.all(gaps(_c_mujoco_episode(robot, ep.qpos[0], ep.command, phys, kp, kv)) < tolerance)
    nominal = realism.Physics(np.float64(1.0), np.float64(1.0), np.float64(1.0), np.ones(8))
    assert np.all(gaps(_c_mujoco_episode(robot, ep.qpos[0], ep.command, nominal, kp, kv)) > tolerance)


def test_sim_config_checks_and_preset():
    with pytest.raises(ConfigError, match="sim.friction"):
        Config().override(["sim.friction=1.2,0.8"]).validate()
    with pytest.raises(ConfigError, match="sim.noise_vel"):
        Config().override(["sim.noise_vel=-1"]).validate()
    with pytest.raises(ConfigError, match="model.obs_delay"):
        Config().override(["model.obs_delay=-2"]).validate()
    assert not Config.paper().sim.enabled
    sim = Config.paper_sim().validate().sim
    assert sim.enabled and sim.motor_model and sim.obs_delay == 3 == Config.paper_sim().model.obs_delay
    assert dataclasses.replace(sim, noise_vel=0.0).enabled
