#!/usr/bin/env bash
# GPU visit for issue 15 (fused planner). Carry .whl. `bash benchmarks/gpu_fused.sh`:
# 1. one CEM plan and 128 vmapped plans at paper sizes through the XLA rollout and the fused Pallas
#    rollout (float32 and bfloat16 products) side by side in one process;
# 2. the paper protocol at 5 seeds with the fused rollout (bench protocol: phases, compile, last
#    episode's speeds and falls), unless NO_PROTOCOL=1;
# 3. the fused kernel's block size (BLOCKS="16 32 128").
# JSON rows in $OUT/fused.jsonl.
source benchmarks/gpu_env.sh
$cli bench plan --seeds 1,128 --repeats 20 --rollout ${ROLLOUTS:-xla,fused,fused-bf16} --json 2>$out/err.txt | tee -a $out/fused.jsonl
tail -5 $out/err.txt
if [ -z "${NO_PROTOCOL:-}" ]; then
  s=$(date +%s)
  $cli bench protocol --preset paper --seeds ${SEEDS:-5} --set cem.rollout=fused --dir /tmp/bp 2>>$out/err.txt | tee -a $out/fused.jsonl
  echo "[protocol wall $(( $(date +%s) - s )) s]"; tail -3 $out/err.txt
fi
for b in ${BLOCKS-16 32 128}; do
  $cli bench plan --seeds 1,128 --repeats 20 --rollout fused,fused-bf16 --set cem.fused_block=$b --json 2>>$out/err.txt | tee -a $out/fused.jsonl
done
true
