#!/usr/bin/env bash
# CUDA graphs for the training update loop: `bash benchmarks/train_graphs.sh` (or the case
# train-graphs of benchmarks/gpu.sh, which sets up the host first). XLA records a compiled
# program's kernels into CUDA graphs (command buffers) by the kinds of operation named in
# --xla_gpu_enable_command_buffer; loops (WHILE) and conditionals are the ones a training phase
# (a scan of updates, each a scan of the loss's recursion) needs to become one graph. A training
# phase at 64 and 5 models (`bench train --preset paper`, 2 epochs of 100 updates; the step loss
# and the fused kernels) runs under XLA's default, with WHILE and CONDITIONAL added, and with
# command buffers off, each in a process of its own: rows in $OUT/train-graphs-{default,loops,off}.jsonl.
# Overrides: PY (python3), PRESET (paper), SEEDS (64,5), ROLLOUTS (step,fused), LIMIT (each run's timeout, 300 s).
set -uo pipefail
out=${OUT:-/tmp/out}; mkdir -p "$out"
py=${PY:-python3}
loops="FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
for variant in default loops off; do
  case $variant in
    default) flags="" ;;
    loops) flags="--xla_gpu_enable_command_buffer=$loops" ;;
    off) flags="--xla_gpu_enable_command_buffer=" ;;
  esac
  all=$(echo "${XLA_FLAGS:-} $flags" | xargs)  # without stray spaces: XLA reads a lone word as a file
  XLA_FLAGS=$all timeout ${LIMIT:-300} $py -m mjx_mbrl.cli bench train --preset ${PRESET:-paper} \
    --seeds ${SEEDS:-64,5} --epochs 2 --updates 100 --loss-rollout ${ROLLOUTS:-step,fused} --json \
    > "$out/train-graphs-$variant.jsonl" 2> "$out/train-graphs-$variant.err"
  rc=$?
  echo "$variant rc $rc"
  $py -c "import json,sys
for l in open(sys.argv[1]):
    r = json.loads(l); print(f\"  {r['seeds']:>3} models {r['loss_rollout']:<8} {1e3 * r['run_s'] / r['updates']:.3f} ms an update\")" \
    "$out/train-graphs-$variant.jsonl" 2>/dev/null
  [ $rc -eq 0 ] || tail -n 3 "$out/train-graphs-$variant.err" | cut -c1-300
done
