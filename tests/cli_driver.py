"""Runs `mjx-mbrl` commands one after another in one process (so they share compiled functions)
and prints their exit codes as a JSON list. With --stop-after N the process ends abruptly
(os._exit(3), no clean-up) once a command has saved N phases or episode batches, as a kill would.

    python tests/cli_driver.py [--stop-after N] '[["train", "--preset", "smoke"], [...]]'
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def spawn(commands: list[list[str]], stop_after: int | None = None, devices: int = 1, timeout: int = 900):
    """This script in a fresh process with `devices` forced host devices; the test process's
    environment (XLA flags, compilation cache) carries over."""
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}")
    stop = ["--stop-after", str(stop_after)] if stop_after else []
    return subprocess.run([sys.executable, __file__, *stop, json.dumps(commands)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=timeout)


def main(argv: list[str]) -> int:
    from mjx_mbrl import cli

    stop = None
    if argv[:1] == ["--stop-after"]:
        stop, argv = int(argv[1]), argv[2:]

    def on_saved(done: int) -> None:
        if stop is not None and done >= stop:
            sys.stderr.flush()
            os._exit(3)

    codes = [cli.main(args, on_saved=on_saved) for args in json.loads(argv[0])]
    print(json.dumps(codes))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
