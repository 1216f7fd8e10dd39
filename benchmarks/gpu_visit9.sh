#!/usr/bin/env bash
# GPU visit for issue 29 items 2-3 (2026-12-19, thirteenth session). Carry .whl. `bash benchmarks/gpu_visit9.sh T|L`
# T: a training round of 64 models profiled (one jax.profiler trace, summarised), then side by side
#    in one process: float32 vs bfloat16 products, loss unroll 1 vs 4, batch 256 x 100 vs 1024 x 25
#    updates an epoch (same windows, 4x fewer dependent steps); at 5 seeds the same; the loss's step
#    vs carried rollout (model.loss_rollout, 64 and 5 seeds); then the host
#    loop's checkpoint I/O at 64 seeds in line vs in the background (10 s steps).
# P: bench protocol --preset paper --seeds 5 with an empty compilation cache, then again with it warm
#    (issue 29 item 4: every compile counted per program, cold and warm figures apart).
# L: `train --preset paper --seeds 64` with model.train_dtype=$DTYPE (default bfloat16), rows to
#    $OUT/paper64_$DTYPE.jsonl (copied every 20 s), wall time printed.
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:10}]" >&2; }
case "${1:-T}" in
T)
  t $cli bench train --preset paper --seeds ${T_SEEDS:-64,5} --epochs 2 --updates 100 --dtype float32,bfloat16 --unroll 1,4 \
    --trace /tmp/trace --json 2>>$out/err_train.txt | tee $out/train_rounds.jsonl
  python3 benchmarks/trace_summary.py /tmp/trace 40 | tee $out/trace_summary.txt | head -30
  # the raw trace only when asked (TRACE_TAR=1): with its parts the call made 9 files and the 9th did not come back
  [ -n "${TRACE_TAR:-}" ] && tar -C /tmp -czf /tmp/trace.tgz trace && split -b 15M /tmp/trace.tgz $out/trace.tgz.
  t $cli bench train --preset paper --seeds 64 --epochs 2 --updates 25 --batch 1024 --dtype float32,bfloat16 \
    --json 2>>$out/err_train.txt | tee -a $out/train_rounds.jsonl
  t $cli bench train --preset paper --seeds 64,5 --epochs 2 --updates 100 --loss-rollout step,carried \
    --json 2>>$out/err_train.txt | tee -a $out/train_rounds.jsonl
  t $cli bench checkpoint --preset paper --seeds 64 --step-s 10 --dir /tmp/bc --json 2>>$out/err_ck.txt | tee $out/checkpoint64.jsonl
  tail -n 3 $out/err_train.txt $out/err_ck.txt | cut -c1-300
  ;;
P)
  rm -rf /tmp/jaxcache
  for c in cold warm; do
    t $cli bench protocol --preset paper --seeds 5 --dir /tmp/bp 2>>$out/err_bp.txt | tee -a $out/protocol5_$c.jsonl
  done
  tail -n 3 $out/err_bp.txt | cut -c1-300
  ;;
L)
  d=${DTYPE:-bfloat16}
  (while true; do [ -f /tmp/l/metrics.jsonl ] && cp /tmp/l/metrics.jsonl $out/paper64_$d.jsonl; sleep 20; done) & syncer=$!
  t timeout ${LIMIT:-560} $cli train --preset paper --seeds 64 --set model.train_dtype=$d --out /tmp/l --no-video \
    --no-progress >/tmp/l.out 2>$out/err_l.txt
  kill $syncer; cp /tmp/l/metrics.jsonl $out/paper64_$d.jsonl; tail -n 3 $out/err_l.txt | cut -c1-300
  ;;
esac
ls -la $out; true
