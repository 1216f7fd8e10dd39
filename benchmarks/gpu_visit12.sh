#!/usr/bin/env bash
# GPU visit for what issue 29's resolution left owed (twenty-fourth session, 2026-12-21), two calls
# of <= 560 s each and a short one (carry .whl):
#   `bash benchmarks/gpu_visit12.sh`   the 64-seed paper protocol with every change of issue 29 on
#       together (fused_sample bfloat16 planning, bfloat16 training) and the rollout archive written
#       in the background: its last episodes (walking, falls) and wall time against
#       docs/results/perf4_h100/protocol64*.jsonl;
#   `bash benchmarks/gpu_visit12.sh U`  the loss's scan unroll at 64 models (1 / 4 / 20: its rows
#       were lost with gpu_visit9.sh T's segfault), float32, the step loss, no trace;
#   `bash benchmarks/gpu_visit6.sh E`  zero-shot turn_right (and turn_left) at paper sizes with the
#       10x yaw-rate weight, window = horizon, 5 forward-trained seeds (ideal simulator).
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:8}]" >&2; }
if [ "${1:-}" = U ]; then
  t timeout ${LIMIT:-540} $cli bench train --preset paper --seeds 64 --epochs 2 --updates 100 --unroll 1,4,20 \
    --json 2>$out/err.txt | tee $out/train_unroll.jsonl
  tail -n 5 $out/err.txt | cut -c1-400; exit 0
fi
t timeout ${LIMIT:-540} $cli bench protocol --preset paper --seeds 64 --set cem.rollout=fused_sample \
  --set cem.fused_dtype=bfloat16 --set model.train_dtype=bfloat16 --dir /tmp/bp64all 2>$out/err.txt \
  | tee $out/protocol64_all.jsonl
tail -n 5 $out/err.txt | cut -c1-400; true
