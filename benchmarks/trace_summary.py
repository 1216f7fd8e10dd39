"""Where a jax.profiler trace's device time goes: `python benchmarks/trace_summary.py DIR [TOP]`.

Reads the newest *.trace.json.gz under DIR (what `mjx-mbrl bench train --trace DIR` writes) and
prints, for the device's streams (the GPU's, or the CPU's XLA threads off the GPU), each kernel
name's total time, call count and share, largest first, grouped under a short kind (gemm, fusion,
reduce, copy/transpose, ...)."""

from __future__ import annotations

import collections
import gzip
import json
import re
import sys
from pathlib import Path


def kind(name: str) -> str:
    n = name.lower()
    for k, pat in (("gemm", r"gemm|cublas|cutlass|matmul|dot|sm90_xmma|nvjet"), ("reduce", r"reduce"),
                   ("copy/transpose", r"copy|transpose|memcpy|memset"), ("scatter/gather", r"scatter|gather"),
                   ("triton", r"triton"), ("fusion", r"fusion|loop_|input_")):
        if re.search(pat, n):
            return k
    return "other"


def summarize(trace: Path, top: int = 25) -> str:
    events = json.loads(gzip.open(trace).read())["traceEvents"]
    names = {(e["pid"]): e["args"]["name"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"}
    device = {p for p, n in names.items() if "/device:GPU" in n} or {p for p, n in names.items() if "/host:CPU" in n}
    per = collections.defaultdict(lambda: [0.0, 0])
    for e in events:
        if e.get("ph") == "X" and e["pid"] in device:
            per[e["name"]][0] += e.get("dur", 0.0)
            per[e["name"]][1] += 1
    total = sum(t for t, _ in per.values()) or 1.0
    kinds = collections.defaultdict(float)
    for n, (t, _) in per.items():
        kinds[kind(n)] += t
    lines = [f"{trace}: {total / 1e3:.1f} ms of device events on {', '.join(sorted(names[p] for p in device))}",
             "by kind: " + ", ".join(f"{k} {100 * t / total:.0f}%" for k, t in sorted(kinds.items(), key=lambda kv: -kv[1]))]
    for n, (t, c) in sorted(per.items(), key=lambda kv: -kv[1][0])[:top]:
        lines.append(f"{100 * t / total:5.1f}%  {t / 1e3:9.2f} ms  {c:7d} calls  {kind(n):14s} {n[:110]}")
    return "\n".join(lines)


if __name__ == "__main__":
    found = sorted(Path(sys.argv[1]).rglob("*.trace.json.gz"), key=lambda p: p.stat().st_mtime)
    if not found:
        sys.exit(f"trace_summary: no *.trace.json.gz under {sys.argv[1]}")
    print(summarize(found[-1], int(sys.argv[2]) if len(sys.argv) > 2 else 25))
