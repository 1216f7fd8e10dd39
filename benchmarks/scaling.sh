#!/usr/bin/env bash
# Multi-GPU scaling of a learning sweep on K GPUs of one host: `bash benchmarks/scaling.sh K` (or the
# case scale:K of benchmarks/gpu.sh, which sets up the host first). The sweep is the paper preset's
# `sweep --kind learning --grid n=1,20 --seeds 32`: 64 runs, 2 settings x 32 seeds, seeds 0-31 alike
# for every K. It runs
#   (a) one process over GPUs 0..K-1 (CUDA_VISIBLE_DEVICES=0,...,K-1): the batch sharded over its K
#       local devices;
#   (b) for K > 1, K processes, process I on GPU I alone (CUDA_VISIBLE_DEVICES=I), joined through
#       jax.distributed with --coordinator 127.0.0.1:PORT --num-processes K --process-id I (the
#       by-hand form of --distributed; docs/GUIDE.md), process 0 writing the files;
# with NCCL_NVLS_ENABLE=0 (no NVLink multicast). Each writes to $OUT/scale-K/{one-process,processes}/:
# time.json (the command's wall time; per process: the host loop's set-up time and each phase's
# run and I/O seconds, one entry per compiled group; the sweep's own wall time), results.csv and
# summary.csv (the sweep's per-setting-and-seed rows and their means), the command's log (a phase's
# first run includes its compile, which $JAX_COMPILATION_CACHE_DIR may hold from a run before). Then it
# compares each run's rows (metrics.jsonl, every episode of every run) with the 1-GPU run's: $REF,
# else the scale:1 run left in $SCALE_DIR/1 on this machine, and prints whether they are equal and
# the largest difference of each metric. Equal device widths give equal rows; other widths can
# round differently in the closed loop (mjx_mbrl/run/sweep.py says why), so "not equal" with small
# differences is rounding, not a bug.
#
# Runs that do not divide over the devices are neither refused nor dropped: core/devices.py `Batch`
# pads the batch (settings x seeds) to a multiple of the device count of all processes with
# copies of its last run, and cuts the copies off every result, so a K that does not divide 64
# wastes the padding's compute (K=3: 66 runs computed for 64) and writes the same 64 runs' rows.
#
# Overrides (for a check on the CPU with forced host devices, see the end of this comment):
#   PY (python3), SCALE_PRESET (paper), SCALE_GRID (n=1,20), SCALE_SEEDS (32), SCALE_SET (extra
#   `--set` items, space-separated), SCALE_DIR (/tmp/scale: the runs' folders, kept for later
#   calls on a warm machine), REF (a 1-GPU run's folder to compare with), LIMIT (560 s for the
#   whole case), SCALE_CPU=1 (no GPUs: (a) gets K forced host devices, each process of (b) one).
#   SCALE_CPU=1 PY=.venv/bin/python SCALE_PRESET=smoke SCALE_GRID=n=1,2 SCALE_SEEDS=2 \
#     OUT=/tmp/o bash benchmarks/scaling.sh 4
set -uo pipefail
K=${1:?usage: bash benchmarks/scaling.sh K (GPUs of this host to use)}
[[ $K =~ ^[1-9][0-9]*$ ]] || { echo "scaling: K must be a positive number of GPUs, got $K" >&2; exit 2; }
PY=${PY:-python3}
preset=${SCALE_PRESET:-paper} grid=${SCALE_GRID:-n=1,20} seeds=${SCALE_SEEDS:-32}
dir=${SCALE_DIR:-/tmp/scale} out=${OUT:-/tmp/out}/scale-$K
limit=${LIMIT:-560} t_end=$(( $(date +%s) + limit ))
sets=(); for s in ${SCALE_SET:-}; do sets+=(--set "$s"); done
export NCCL_NVLS_ENABLE=0 PYTHONUNBUFFERED=1
if [ "${SCALE_CPU:-0}" = 1 ]; then
  export JAX_PLATFORMS=cpu
else
  gpus=$(nvidia-smi -L 2>/dev/null | grep -c '^GPU')
  [ "$gpus" -ge "$K" ] || { echo "scaling: K=$K GPUs asked, this host has ${gpus:-0}" >&2; exit 2; }
fi
mkdir -p "$dir" "$out"
args=(sweep --kind learning --preset "$preset" --grid "$grid" --seeds "$seeds" "${sets[@]}" --no-progress)

# one command of the CLI, its phase times recorded: the host loop's Result of every compiled group
cat > "$dir/timed.py" <<'EOF'
import json, sys, time
from mjx_mbrl.run import runner

record, learn = [], runner.learn


def timed(job, opts):
    res = learn(job, opts)
    record.append({"setup_s": round(res.setup_s, 2),
                   "phases": [{k: round(v, 3) if isinstance(v, float) else v for k, v in t.items()} for t in res.timings]})
    return res


runner.learn = timed
from mjx_mbrl.cli import main as cli  # noqa: E402

path, argv = sys.argv[1], sys.argv[2:]
t0 = time.perf_counter()
rc = cli.main(argv)
out = {"argv": argv, "rc": rc, "wall_s": round(time.perf_counter() - t0, 2), "groups": record}
try:
    out["sweep_wall_s"] = json.load(open(argv[argv.index("--out") + 1] + "/summary.json"))["wall_s"]
except (OSError, ValueError, KeyError):
    pass
json.dump(out, open(path, "w"), indent=1)
sys.exit(rc)
EOF

# rows of run $1 against run $2's (called $3): equal, or the largest difference per metric
compare() {
  "$PY" - "$1" "$2" "$3" <<'EOF'
import json, sys
from pathlib import Path


def rows(d):
    key = lambda r: (r["setting"], r["seed"], r["episode"])
    return {key(r): r for r in map(json.loads, (Path(d) / "metrics.jsonl").read_text().splitlines())}


a, b, what = rows(sys.argv[1]), rows(sys.argv[2]), sys.argv[3]
if a.keys() != b.keys():
    print(f"rows equal to {what}: no (other runs or episodes: {len(a)} rows against {len(b)})")
    sys.exit(0)
differ = [k for k in a if a[k] != b[k]]
num = [m for m, v in next(iter(a.values())).items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
big = {m: max(abs(a[k][m] - b[k][m]) for k in a) for m in num}
falls = sum(a[k]["fell"] != b[k]["fell"] for k in a)
print(f"rows equal to {what}: {'yes' if not differ else 'no'} ({len(differ)} of {len(a)} rows differ)"
      + ("" if not differ else "; largest |difference|: " + ", ".join(f"{m} {v:g}" for m, v in big.items() if v)
         + f"; falls differ in {falls}"))
EOF
}

# run NAME PROCESSES: (a) with 1 process, (b) with K, into $dir/K/NAME, copied to $out/NAME
run() {
  local name=$1 n=$2 folder="$dir/$K/$1" left=$(( t_end - $(date +%s) )) pids=() rc=0 i
  [ $left -gt 30 ] || { echo "$name: no time left (LIMIT=$limit s)" | tee -a "$out/scale.log"; return 1; }
  rm -rf "$folder"; mkdir -p "$out/$name"
  local s=$(date +%s) port=$(( 20000 + RANDOM % 20000 ))
  if [ "$n" = 1 ]; then
    if [ "${SCALE_CPU:-0}" = 1 ]; then
      XLA_FLAGS="${XLA_FLAGS:-} --xla_force_host_platform_device_count=$K" timeout $left \
        "$PY" "$dir/timed.py" "$out/$name/time.json" "${args[@]}" --out "$folder" > "$out/$name/log" 2>&1
    else
      CUDA_VISIBLE_DEVICES=$(seq -s, 0 $((K - 1))) timeout $left \
        "$PY" "$dir/timed.py" "$out/$name/time.json" "${args[@]}" --out "$folder" > "$out/$name/log" 2>&1
    fi
    rc=$?
  else
    for i in $(seq 0 $((n - 1))); do
      if [ "${SCALE_CPU:-0}" = 1 ]; then
        XLA_FLAGS="${XLA_FLAGS:-} --xla_force_host_platform_device_count=1" timeout $left \
          "$PY" "$dir/timed.py" "$out/$name/time-p$i.json" "${args[@]}" --out "$folder" \
          --coordinator 127.0.0.1:$port --num-processes $n --process-id $i > "$out/$name/log-p$i" 2>&1 &
      else
        CUDA_VISIBLE_DEVICES=$i timeout $left \
          "$PY" "$dir/timed.py" "$out/$name/time-p$i.json" "${args[@]}" --out "$folder" \
          --coordinator 127.0.0.1:$port --num-processes $n --process-id $i > "$out/$name/log-p$i" 2>&1 &
      fi
      pids+=($!)
    done
    for p in "${pids[@]}"; do wait "$p" || rc=$?; done
  fi
  cp "$folder"/{results.csv,summary.csv,summary.json,metrics.jsonl} "$out/$name/" 2>/dev/null
  local line; line=$(printf '%-12s K=%-2d processes %-2d rc %3d  wall %5d s' "$name" "$K" "$n" $rc $(( $(date +%s) - s )))
  echo "$line" | tee -a "$out/scale.log"
  [ $rc = 0 ] || { tail -n 3 "$out/$name"/log* | cut -c1-300; return $rc; }
  phases "$out/$name" | sed 's/^/  /' | tee -a "$out/scale.log"
  local ref=${REF:-$dir/1/one-process}
  if [ "$folder" = "$ref" ]; then
    echo "  (the 1-GPU run: the others compare with it)" | tee -a "$out/scale.log"
  elif [ -f "$ref/metrics.jsonl" ]; then
    compare "$folder" "$ref" "the 1-GPU run's" | sed 's/^/  /' | tee -a "$out/scale.log"
  else
    echo "  no 1-GPU run to compare with ($ref: run scale:1 first on this machine, or give REF)" | tee -a "$out/scale.log"
  fi
  if [ "$n" -gt 1 ] && [ -f "$dir/$K/one-process/metrics.jsonl" ]; then  # the same devices, other processes
    compare "$folder" "$dir/$K/one-process" "one process's over the same $K devices" | sed 's/^/  /' | tee -a "$out/scale.log"
  fi
}

# process 0's seconds per phase (summed over the compiled groups) and the sweep's wall time
phases() {
  "$PY" - "$1" <<'EOF'
import json, sys
from pathlib import Path

d = Path(sys.argv[1])
t = json.loads((d / "time.json" if (d / "time.json").exists() else d / "time-p0.json").read_text())
run, io = {}, {}
for g in t["groups"]:
    for p in g["phases"]:
        run[p["step"]] = run.get(p["step"], 0) + p["run_s"]
        io[p["step"]] = io.get(p["step"], 0) + p["io_s"]
print(f"process 0: command {t['wall_s']:.1f} s, sweep {t.get('sweep_wall_s', float('nan')):.1f} s, set-up "
      f"{sum(g['setup_s'] for g in t['groups']):.1f} s; per phase (run + I/O): "
      + ", ".join(f"{k} {run[k]:.1f} + {io[k]:.1f} s" for k in run))
EOF
}

status=0
run one-process 1 || status=$?
[ "$K" -gt 1 ] && { run processes "$K" || status=$?; }
exit $status
