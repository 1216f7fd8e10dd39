"""Runs `mjx-mbrl` commands one after another in one process (so they share compiled functions)
and prints their exit codes as a JSON list. With --stop-after N the process ends abruptly
(os._exit(3), no clean-up) once a command has saved N phases or episode batches, as a kill would;
with --kill-at WHERE:N it kills itself (SIGKILL) at the N-th WHERE event (see `inject`).

    python tests/cli_driver.py [--stop-after N] [--kill-at commit:3] '[["train", "--preset", "smoke"], [...]]'
"""

import contextlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def spawn(commands: list[list[str]], stop_after: int | None = None, devices: int = 1, timeout: int = 900,
          kill_at: str | None = None):
    """This script in a fresh process with `devices` forced host devices; the test process's
    environment (XLA flags, compilation cache) carries over."""
    env = dict(os.environ, PYTHONPATH=str(ROOT),
               XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}")
    opts = (["--stop-after", str(stop_after)] if stop_after else []) + (["--kill-at", kill_at] if kill_at else [])
    return subprocess.run([sys.executable, __file__, *opts, json.dumps(commands)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=timeout)


def spawn_processes(commands: list[list[str]], processes: int = 2, devices: int = 2, timeout: int = 900):
    """This script in `processes` fresh processes joined by jax.distributed (a coordinator on a free
    local port), each with `devices` forced host devices. Returns the processes' CompletedProcess-like
    results."""
    import socket
    import time
    from types import SimpleNamespace

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    procs = []
    for i in range(processes):
        env = dict(os.environ, PYTHONPATH=str(ROOT), MJX_MBRL_COORDINATOR=f"127.0.0.1:{port}",
                   MJX_MBRL_NUM_PROCESSES=str(processes), MJX_MBRL_PROCESS_ID=str(i),
                   XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}")
        procs.append(subprocess.Popen([sys.executable, __file__, json.dumps(commands)], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT))
    deadline = time.monotonic() + timeout
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        out.append(SimpleNamespace(returncode=p.returncode, stdout=stdout, stderr=stderr))
    return out


@contextlib.contextmanager
def inject(where: str, n: int, action):
    """Call action(path) at the n-th (1-based) `where` event, before the event happens:
    'commit' = orbax's final rename of a checkpoint step (every file of the step written, the step
    not yet complete); 'rollout' = a phase's rollout archive (written just before its checkpoint);
    'write' = an atomic JSON/JSONL write (metrics.jsonl, summary.json)."""
    from mjx_mbrl.io import results

    seen = [0]

    def hit(path) -> None:
        seen[0] += 1
        if seen[0] == n:
            action(path)

    saved = os.rename, results.save_rollout, results._replace
    if where == "commit":
        def rename(src, dst, *a, **kw):
            if Path(dst).name.isdigit() and ".orbax-checkpoint-tmp" in str(src):
                hit(dst)
            return saved[0](src, dst, *a, **kw)
        os.rename = rename
    elif where == "rollout":
        def save_rollout(out, *a, **kw):
            hit(out)
            return saved[1](out, *a, **kw)
        results.save_rollout = save_rollout
    elif where == "write":
        def replace(path, text):
            hit(path)
            return saved[2](path, text)
        results._replace = replace
    else:
        raise ValueError(where)
    try:
        yield
    finally:
        os.rename, results.save_rollout, results._replace = saved


def _kill(path) -> None:
    sys.stderr.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def main(argv: list[str]) -> int:
    from mjx_mbrl.cli import main as cli

    stop = kill = None
    while argv[0].startswith("--"):
        if argv[0] == "--stop-after":
            stop = int(argv[1])
        else:
            where, n = argv[1].split(":")
            kill = inject(where, int(n), _kill)
        argv = argv[2:]

    def on_saved(done: int) -> None:
        if stop is not None and done >= stop:
            sys.stderr.flush()
            os._exit(3)

    with kill or contextlib.nullcontext():
        codes = [cli.main(args, on_saved=on_saved) for args in json.loads(argv[0])]
    print(json.dumps(codes))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
