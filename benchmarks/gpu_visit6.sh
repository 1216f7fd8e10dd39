#!/usr/bin/env bash
# GPU visit owed from the last round (2026-12-17, seventh session). Carry .whl. `bash benchmarks/gpu_visit6.sh C|E`.
# C: bench protocol at 64 seeds with the fused planner (the 64-seed budget's fused counterpart).
# E: forward-trained paper seeds (fused planner), then zero-shot turn_right (and turn_left again, same
#    seeds) with the 10x yaw-rate weight and the window = horizon (75): the paper-sized pair of last
#    round's turn_left 14.0 deg/s.
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:8}]"; }
zs() {  # zs CHECKPOINT TASK NAME [--set ...]: one zero-shot episode per seed, 5 seeds
  local ck=$1 task=$2 name=$3; shift 3
  t $cli zero-shot --checkpoint $ck --task $task --seeds 5 --no-video --out /tmp/$name "$@" 2>>$out/err_zs.txt | tail -2
  mkdir -p /tmp/zs_ideal/$name; cp /tmp/$name/{metrics.jsonl,summary.json,xy.png} /tmp/zs_ideal/$name/ 2>/dev/null
  tar -C /tmp -czf $out/zs_ideal.tgz zs_ideal
}
case "${1:-C}" in
C)
  t $cli bench protocol --preset paper --seeds 64 --set cem.rollout=fused --dir /tmp/bp 2>>$out/err_bp.txt | tee -a $out/budget_64.jsonl
  tail -3 $out/err_bp.txt
  ;;
E)
  t $cli train --preset paper --seeds 5 --set cem.rollout=fused --out /tmp/fwd --no-video --no-progress 2>$out/err_fwd.txt | tail -1
  cp /tmp/fwd/metrics.jsonl $out/paper_fused_metrics.jsonl; tail -3 $out/err_fwd.txt
  for task in turn_right turn_left; do
    zs /tmp/fwd $task zs_${task}_w75_x10 --set task.yaw_rate_window=75 --set task.yaw_rate_weight=0.01
  done
  ;;
esac
true
