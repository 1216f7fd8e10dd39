"""Shared fixtures: one Robot and one compiled rollout for the whole test run (MJX compiles are slow
on CPU), and JAX's persistent compilation cache so reruns skip them."""

import os
from pathlib import Path

# The suite is mostly XLA compiling MJX graphs; LLVM's optimisation passes are a quarter of that and
# buy little for test-sized runs. XLA:CPU's MLIR fusion emitters compile the MJX graphs slower than
# the older emitters (a cold smoke `train` 31-40 s -> 22 s on 2 cores). Subprocesses that the tests
# start inherit the flags, so results compared across processes are computed alike.
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false").strip()

import jax  # noqa: E402
import pytest  # noqa: E402

# One cache for this process, the CLI called in-process (it reads the variable) and subprocesses.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parent.parent / ".cache" / "jax"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
# Every compile, however short: spawned CLI processes repeat many small programs (the CLI keeps JAX's
# 1 s default for users; it reads the same variable).
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
jax.config.update("jax_persistent_cache_min_compile_time_secs", float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))

from mjx_mbrl.core.config import Config  # noqa: E402
from mjx_mbrl.sim.robot import Robot  # noqa: E402
from mjx_mbrl.core.rollout import rollout  # noqa: E402

STAND_STEPS = 834  # 5 s at 6 ms
ISAS = ("SSE4_2", "AVX", "AVX2", "AVX512")


def pytest_addoption(parser):
    parser.addoption("--isa", choices=ISAS, default=None,
                     help="compile XLA:CPU as for a CPU with at most this instruction set (a CPU of the CI "
                          "type lacks AVX-512); spawned processes inherit it. `pytest --isa AVX2 -m equality` "
                          "reruns the tests that compare two runs for equality")


def pytest_configure(config):
    config.addinivalue_line("markers", "equality: compares two runs for equality (exact by construction, "
                                       "or before a closed loop can amplify rounding, or to a measured spread)")
    isa = config.getoption("--isa")
    if isa:  # read when XLA's CPU backend starts, i.e. at the first computation, after this
        os.environ["XLA_FLAGS"] += f" --xla_cpu_max_isa={isa}"


@pytest.fixture(scope="session")
def cfg():
    return Config.smoke().validate()


@pytest.fixture(scope="session")
def robot(cfg):
    return Robot(cfg.robot, cfg.tg)


@pytest.fixture(scope="session")
def run_robot(robot):
    """Jitted (state, actions (834, 12)) -> (qpos, obs, done, nan, loop residual, toe heights)."""
    record = lambda s, a: (s.data.qpos, s.obs, s.done, s.nan, robot.loop_residual(s.data),
                        robot.toe_positions(s.data)[:, 2])
    return jax.jit(lambda s, a: rollout(robot.step, s, a, record)[1])


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """A whole smoke-preset learning run for 2 seeds: (out folder, metrics rows)."""
    from mjx_mbrl.run import runner
    from mjx_mbrl.run.host import Options

    out = tmp_path_factory.mktemp("run") / "smoke"
    rows = runner.run(Config.smoke().validate(), 2, Options(out, progress=False, tensorboard=True))
    return out, rows
