"""Config validation and overrides: every bad value gets one line naming the field, before anything
is compiled; argparse errors name the argument."""

import json

import jax
import pytest

from mjx_mbrl.cli import main as cli
from mjx_mbrl.baselines.config import learners
from mjx_mbrl.core.config import (CEMConfig, Config, ConfigError, LoopConfig, ModelConfig, MPCConfig, RobotConfig,
                                  SimConfig, TaskConfig, TGConfig, preset)
from mjx_mbrl.io.checkpoint import RunMeta, _with_learner


@pytest.mark.parametrize("change, field", [
    (dict(robot=RobotConfig(control_dt=0.0)), "robot.control_dt"),
    (dict(robot=RobotConfig(extension_min=2.0)), "robot.extension_min"),
    (dict(robot=RobotConfig(xml_path="/no/such.xml")), "robot.xml_path"),
    (dict(tg=TGConfig(stance_phase=7.0)), "tg.stance_phase"),
    (dict(tg=TGConfig(phase_offsets=(0.0, 0.5))), "tg.phase_offsets"),
    (dict(tg=TGConfig(frequency=100.0)), "tg.frequency"),
    (dict(task=TaskConfig(name="moonwalk")), "task.name"),
    (dict(task=TaskConfig(episode_time=-1.0)), "task.episode_time"),
    (dict(cem=CEMConfig(horizon=0)), "cem.horizon"),
    (dict(cem=CEMConfig(horizon=-5)), "cem.horizon"),
    (dict(cem=CEMConfig(elites=500)), "cem.elites"),
    (dict(cem=CEMConfig(gamma=1.5)), "cem.gamma"),
    (dict(model=ModelConfig(multi_step=2000)), "model.multi_step"),
    (dict(model=ModelConfig(finetune="first")), "model.finetune"),
    (dict(model=ModelConfig(prior_weight=0.0)), "model.prior_weight"),
    (dict(model=ModelConfig(ensemble=0)), "model.ensemble"),
    (dict(model=ModelConfig(loss_rollout="pallas")), "model.loss_rollout"),
    (dict(model=ModelConfig(hidden=(64, 64), loss_rollout="carried")), "model.loss_rollout"),
    (dict(model=ModelConfig(hidden=(64, 64), loss_rollout="fused")), "model.loss_rollout"),
    (dict(mpc=MPCConfig(replan_every=100)), "mpc.replan_every"),
    (dict(mpc=MPCConfig(latency=20)), "mpc.latency"),
    (dict(mpc=MPCConfig(mode="fast")), "mpc.mode"),
    (dict(loop=LoopConfig(total_episodes=37)), "loop.total_episodes"),
    # upper bounds: against the episode's 1250 steps, half a turn, what the legs can carry
    (dict(sim=SimConfig(obs_delay=1250)), "sim.obs_delay"),
    (dict(model=ModelConfig(obs_delay=1250)), "model.obs_delay"),
    (dict(cem=CEMConfig(horizon=1251)), "cem.horizon"),
    (dict(sim=SimConfig(noise_motor=1e30)), "sim.noise_motor"),
    (dict(sim=SimConfig(noise_vel=100.0)), "sim.noise_vel"),
    (dict(task=TaskConfig(name="speed:1e9")), "task.name"),
    (dict(task=TaskConfig(top_speed=5.0)), "task.top_speed"),
])
def test_config_errors_name_the_field(change, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")) as e:
        Config().replace(**change).validate()
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("assignment, field", [
    ("cem.horizon=abc", "cem.horizon"), ("cem.nope=1", "cem.nope"), ("mpc.mode=fast", "mpc.mode"),
    ("cem.horizon=0", "cem.horizon")])
def test_overrides_fail_naming_the_field(assignment, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        Config().override([assignment]).validate()


@pytest.mark.parametrize("assignment, field", [
    ("ppo.num_envs=3", "ppo.num_envs"), ("ppo.discounting=1.0", "ppo.discounting"),
    ("ppo.policy_hidden=", "ppo.policy_hidden"), ("sac.min_replay_size=10000000", "sac.min_replay_size"),
    ("sac.learning_rate=nan", "sac.learning_rate"), ("ppo.batch_size=x", "ppo.batch_size")])
def test_learner_errors_name_the_field(assignment, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")) as e:
        learners("paper", [assignment])
    assert "\n" not in str(e.value)


def test_the_learners_are_the_baselines_own():
    """A model's config carries no PPO / SAC section (so a resume compares none); an older
    checkpoint's config JSON that carries them still loads, and a policy saved then finds its
    learner's section there; the smoke preset's learners are small."""
    cfg = Config.smoke()
    assert not {"ppo", "sac"} & set(cfg.to_dict())
    with pytest.raises(ConfigError, match="ppo"):
        cfg.override(["ppo.num_envs=2"])
    old = {**cfg.to_dict(), "ppo": {"num_envs": 4, "policy_hidden": [16]}, "sac": {"hidden": [16]}}
    assert Config.from_dict(old) == cfg
    policy = _with_learner(RunMeta(kind="policy", done=1, ident={"algo": "ppo"}), old)
    assert policy.ident["learner"] == old["ppo"]
    model = RunMeta(kind="model", done=1)
    assert _with_learner(model, old) == model
    assert learners("smoke").ppo.num_envs == 4 and learners("paper").ppo.num_envs == 8192
    assert Config().override(["cem.horizon=50", "model.hidden=64,64"]).validate().model.hidden == (64, 64)


def test_unknown_preset_lists_known():
    with pytest.raises(ConfigError, match="known: paper, paper_sim, laptop, laptop_fast, fast, fast_sim, smoke"):
        preset("nope")


def test_bad_value_is_refused_before_any_compile(tmp_path, monkeypatch, capsys):
    import mjx_mbrl.baselines.brax_train  # noqa: F401  (imported first: optax jits at import time)
    import mjx_mbrl.run.runner  # noqa: F401

    def compiled(*args, **kwargs):
        raise AssertionError("something was jitted before the config was validated")

    monkeypatch.setattr(jax, "jit", compiled)
    for argv in (["train", "--set", "cem.horizon=-5"], ["train", "--preset", "smoke", "--set", "model.hidden=0"],
                 ["baseline", "--algo", "ppo", "--steps", "10", "--set", "ppo.num_envs=3"]):
        out = tmp_path / "o"
        assert cli.main(argv + ["--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and argv[-1].split("=")[0] in err[0], err
        assert not out.exists()


@pytest.mark.parametrize("args, name", [(["bench", "step", "--envs", "0"], "--envs"),
                                        (["bench", "train", "--dtype", "f16"], "--dtype"),
                                        (["demo", "--seconds", "-1"], "--seconds"),
                                        (["train", "--preset", "huge"], "--preset"),
                                        (["baseline", "--algo", "ppo"], "--steps")])
def test_argument_errors_name_the_argument(args, name, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(args)
    assert e.value.code == 2
    errors = [l for l in capsys.readouterr().err.splitlines() if "error:" in l]
    assert len(errors) == 1 and name in errors[0], errors


@pytest.mark.parametrize("assignment, field", [
    ("explore.swing_std=nan", "explore.swing_std"), ("task.top_speed=nan", "task.top_speed"),
    ("task.name=speed:nan", "task.name"), ("model.learning_rate=inf", "model.learning_rate"),
    ("robot.fall_height=nan", "robot.fall_height"), ("tg.phase_offsets=0,nan,0,0", "tg.phase_offsets")])
def test_non_finite_values_are_refused(assignment, field, tmp_path, capsys):
    """NaN and inf pass checks such as `x < 0` unseen; each is refused in one line naming the field."""
    out = tmp_path / "o"
    assert cli.main(["train", "--preset", "smoke", "--set", assignment, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and ("finite" in err[0]), err
    assert not out.exists()


def test_unusable_out_is_refused_before_any_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for argv, match in ((["train", "--preset", "smoke", "--out", str(afile)], "not a folder"),
                        (["train", "--preset", "smoke", "--out", str(afile / "run")], "is a file"),
                        (["zero-shot", "--checkpoint", str(tmp_path), "--task", "backward", "--out", str(afile)],
                         "not a folder"),
                        (["render", str(tmp_path / "r.npz"), "--out", str(tmp_path)], "give a file name"),
                        # a system folder that permissions call writable (to root), where nothing can be made
                        (["train", "--preset", "smoke", "--out", "/proc"], "not writable"),
                        (["train", "--preset", "smoke", "--out", "/proc/run"], "cannot write in /proc"),
                        (["render", str(tmp_path / "r.npz"), "--out", "/proc/x.mp4"], "cannot write in /proc")):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0], err
    assert afile.read_text() == "x"
    with pytest.raises(SystemExit) as e:  # an empty --out would be the current folder
        cli.main(["train", "--preset", "smoke", "--out", ""])
    assert e.value.code == 2 and "--out: an empty path" in capsys.readouterr().err


def test_a_checkpoint_config_from_a_moved_clone_finds_this_copys_mjcf(tmp_path):
    """A saved config names the MJCF by absolute path: read where that folder no longer exists (a
    moved clone, another machine), the package's own minitaur.xml is used; a user's own MJCF that is
    missing stays as saved, so validation names it."""
    d = Config.smoke().to_dict()
    d["robot"]["xml_path"] = "/gone/clone/assets/minitaur.xml"
    assert Config.from_dict(d).robot.xml_path == Config().robot.xml_path
    d["robot"]["xml_path"] = str(tmp_path / "my_robot.xml")
    with pytest.raises(ConfigError, match="robot.xml_path: no such file"):
        Config.from_dict(d).validate()


def test_fast_preset_is_the_paper_protocol_retrained_after_every_episode():
    """`fast` differs from `paper` in three fields only (one exploration episode, a retrain
    after every episode, an ensemble of 3), and its protocol collects the same 36 episodes: 1
    exploration episode, then 35 rounds of one MPC episode, each after a retrain."""
    from mjx_mbrl.learn import loop

    fast = preset("fast").validate()
    assert sorted(fast.differences(Config.paper())) == ["explore.episodes", "loop.episodes_per_round", "model.ensemble"]
    steps = loop.phases(fast)
    assert steps == ["explore"] + ["train", "collect"] * 35 + ["train"]
    assert fast.explore.episodes + steps.count("collect") * fast.loop.episodes_per_round == 36


def test_fast_sim_is_the_fast_levers_on_the_rough_robot():
    """`fast_sim` is paper_sim with fast's three levers: the rough robot and its delay-aware learner
    (3 steps late, a DC motor model, randomized friction), one exploration episode, a retrain after
    every episode and an ensemble of 3; the `--set` form the GPU scripts used before is the same
    config."""
    fs = preset("fast_sim")
    assert sorted(fs.differences(Config.paper_sim())) == ["explore.episodes", "loop.episodes_per_round",
                                                          "model.ensemble"]
    assert (fs.explore.episodes, fs.loop.episodes_per_round, fs.model.ensemble) == (1, 1, 3)
    assert fs.model.obs_delay == fs.sim.obs_delay == 3 and fs.sim.motor_model and fs.sim.friction == (0.8, 1.5)
    assert fs == preset("paper_sim").override(["explore.episodes=1", "loop.episodes_per_round=1", "model.ensemble=3"])


def test_laptop_fast_is_the_laptop_preset_with_the_levers_and_half_the_episodes():
    """`laptop_fast` (train's default) differs from `laptop` in the levers' fields and the CEM's
    shape only; its model-step budget per plan is the laptop's (5 x 120 = 3 x 200 samples of 50
    steps), its buffer the laptop's (so the same shapes as a longer run of it), and its protocol
    collects 18 episodes: 1 exploration episode, then 17 rounds of one MPC episode."""
    from mjx_mbrl.learn import loop

    lf, lap = preset("laptop_fast"), preset("laptop")
    assert sorted(lf.differences(lap)) == ["cem.elites", "cem.iterations", "cem.population", "cem.rollout",
                                           "explore.episodes", "loop.episodes_per_round", "loop.total_episodes",
                                           "model.ensemble", "model.hidden", "model.loss_rollout"]
    assert lf.cem.iterations * lf.cem.population == lap.cem.iterations * lap.cem.population
    assert lf.buffer == lap.buffer
    steps = loop.phases(lf)
    assert steps == ["explore"] + ["train", "collect"] * 17 + ["train"]
    assert lf.explore.episodes + steps.count("collect") == 18 == lf.loop.total_episodes


def test_sizes_that_cannot_fit_are_refused_before_any_compile(tmp_path, monkeypatch, capsys):
    """Sizes whose arrays cannot fit the device's memory (here: the machine's) are refused in one
    line naming the figure and what to shrink, before anything compiles or the folder exists, from
    the command line and from the host loop alike; the 64-seed paper-preset runs of docs/RESULTS.md
    are estimated below an H100's 80 GB, so they are not refused."""
    import mjx_mbrl.run.runner  # noqa: F401  (imported first: optax jits at import time)
    from mjx_mbrl.core import devices
    from mjx_mbrl.run import host

    monkeypatch.setattr(jax, "jit", lambda *a, **k: (_ for _ in ()).throw(AssertionError("jitted")))
    out = tmp_path / "o"
    for argv, shrink in ((["--set", "cem.population=100000000", "--set", "cem.elites=4"], "cem.population"),
                         (["--set", "cem.iterations=1000000"], "cem.iterations"),
                         (["--seeds", "100000000"], "--seeds")):
        assert cli.main(["train", "--preset", "smoke", *argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "device memory" in err[0] and shrink in err[0], err
        assert not out.exists()

    class Huge(host.Job):
        cfg, kind, steps, labels = Config.smoke().override(["cem.iterations=1000000"]).validate(), "model", ["x"], [{}]

    with pytest.raises(ConfigError, match="device memory"):
        host.run(Huge(), host.Options(out))
    assert not out.exists()
    assert sum(devices.run_bytes(preset("paper"), 64).values()) < 80e9


def test_values_past_what_the_robot_can_do_are_refused_and_what_it_did_is_not(capsys):
    """The bounds refuse the values that cannot make sense on a smoke run (100-step episodes) and
    let through what the robot was measured doing: the paper's 0.66 m/s target, the 0.71 m/s
    PyBullet runs of docs/RESULTS.md, paper_sim's 3-step delay and noise."""
    for assignment, field in (("sim.obs_delay=1000", "sim.obs_delay"), ("cem.horizon=1000", "cem.horizon"),
                              ("task.name=speed:1e9", "task.name"), ("sim.noise_motor=1e30", "sim.noise_motor")):
        assert cli.main(["train", "--preset", "smoke", "--set", assignment, "--out", "/tmp/never"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and field in err[0], err
    preset("paper_sim").override(["task.name=speed:0.71"]).validate()
    # a list's bad element is named
    with pytest.raises(ConfigError, match="cannot read 'abc'"):
        Config().override(["model.hidden=32,abc"])


def test_arguable_inputs_get_a_refusal_or_a_word(tmp_path, monkeypatch, capsys):
    """A grid that names a value twice is refused (it would silently be one setting); --resume of
    a folder with no run says it starts afresh; an empty model.hidden says the model is linear."""
    from mjx_mbrl.run import host, runner, sweep

    for spec, word in (("horizon=24,24", "given twice"), ("gamma=0.5,.5", "again")):
        with pytest.raises(ConfigError, match=word):
            sweep.parse_grid(Config.smoke().validate(), [spec], "planner")
    with host.claim(tmp_path / "empty", "model", resume=True):
        pass
    assert "holds no run to resume: starting afresh" in capsys.readouterr().err
    row = {"episode": 0, "env_steps": 1, "return": 0.0, "mean_speed_const": 0.0, "fell": False, "mean_yaw_rate_const": 0.0}
    monkeypatch.setattr(runner, "run", lambda *a: [row])
    assert cli.main(["train", "--preset", "smoke", "--set", "model.hidden=", "--out", str(tmp_path / "lin")]) == 0
    printed = capsys.readouterr()
    assert "the dynamics model is linear" in printed.err
    assert json.loads(printed.out)["physics"] == "jax"  # the summary names the physics: auto on a CPU
