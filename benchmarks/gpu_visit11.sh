#!/usr/bin/env bash
# GPU visit for what issue 29 still owes after the twenty-third session's H100 figures (2026-12-21),
# in one call of <= 560 s (carry .whl): `bash benchmarks/gpu_visit11.sh`
# 1. benchmarks/kernels.py (its first run failed on a stale name): the chunked 32-128-sample blocks,
#    bfloat16's error against the XLA rollout and its times;
# 2. one plan at 1, 15 (the 5-seed protocol's batch) and 192 vmapped: xla beside fused_sample
#    float32 and bfloat16 at 16 samples a program (whether paper's default on a GPU should move);
# 3. the loss's recursion forms at 64 models (benchmarks/loss_forms.py: step, light, carried);
# 4. the 5-seed protocol's compiles, cold then warm (6 episodes: the compiles are the figure).
# A second call, `bash benchmarks/gpu_visit11.sh B`: the 64-seed time budget (bench protocol --preset
# paper --seeds 64: every phase timed, the collect phases split into planning and simulation).
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:8}]" >&2; }
end=$(( $(date +%s) + ${LIMIT:-540} ))
left() { echo $(( end - $(date +%s) )); }
if [ "${1:-}" = B ]; then
  t timeout $(left) $cli bench protocol --preset paper --seeds 64 --dir /tmp/bp64 2>$out/err.txt | tee $out/protocol64.jsonl
  tail -n 5 $out/err.txt | cut -c1-400; exit 0
fi
t timeout 150 python3 benchmarks/kernels.py --preset paper --vmap 192 2>$out/err.txt | tee $out/kernels.jsonl
for r in "xla,fused_sample" "fused_sample-bf16"; do
  [ $(left) -gt 20 ] || break
  t timeout $(( $(left) < 120 ? $(left) : 120 )) $cli bench plan --preset paper --seeds 1,15,192 --repeats 20 \
    --rollout $r --block 16 --json 2>>$out/err.txt | tee -a $out/plan.jsonl
done
[ $(left) -gt 30 ] && t timeout 90 python3 benchmarks/loss_forms.py --preset paper --seeds 64 2>>$out/err.txt | tee $out/loss_forms.jsonl
for c in cold warm; do  # the phases' programs are new to this machine's cache the first time
  [ $(left) -gt 40 ] || break
  t timeout $(( $(left) - 5 )) $cli bench protocol --preset paper --seeds 5 --set loop.total_episodes=6 \
    --dir /tmp/bp_$c 2>>$out/err.txt | tee -a $out/protocol5_6ep.jsonl
done
tail -n 5 $out/err.txt | cut -c1-400
ls -la $out; true
