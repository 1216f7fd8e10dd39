#!/usr/bin/env bash
# GPU visit for issue 29 item 1 (2026-12-21, seventeenth session). Carry .whl. `bash benchmarks/gpu_visit10.sh`
# One plan at paper sizes (5 x 400 x 75, MLP 256 tanh), alone and 192 vmapped (64 seeds x 3
# episodes), side by side in one process: the XLA path, last round's kernel (fused, block 16) and
# the second design (fused_sample: the sampling in the kernel, weights loaded once a program) at
# 16-128 samples a program, float32 and bfloat16 products; before that the kernels alone
# (benchmarks/kernels.py: each checked against the XLA rollout on the card, then timed).
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:10}]" >&2; }
end=$(( $(date +%s) + ${LIMIT:-300} ))
t timeout ${KLIMIT:-170} python3 benchmarks/kernels.py --preset paper --vmap 192 2>$out/err_kernels.txt | tee $out/kernels.jsonl
tail -n 3 $out/err_kernels.txt | cut -c1-400
for spec in "xla,fused 16" "fused_sample ${BLOCKS:-16,32,64,128}" "fused_sample-bf16 ${BLOCKS_BF16:-32,64}"; do
  set -- $spec
  left=$(( end - $(date +%s) )); [ $left -gt 10 ] || break
  t timeout $left $cli bench plan --preset paper --seeds 1,192 --repeats ${REPEATS:-20} \
    --rollout $1 --block $2 --json 2>>$out/err_plan.txt | tee -a $out/plan_v2.jsonl
done
tail -n 5 $out/err_plan.txt | cut -c1-400
python3 - $out/plan_v2.jsonl <<'PY'
import json, sys
for l in open(sys.argv[1]):
    r = json.loads(l)
    print(f"{r['seeds']:>4} {r['rollout']:>13} {r['fused_dtype']:>8} block {r['fused_block']:>3}: {r['median_ms']:>8} ms")
PY
