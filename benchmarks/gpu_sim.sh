#!/usr/bin/env bash
# GPU visit for issue 16. Carry .whl. `bash benchmarks/gpu_sim.sh`:
# 1. train --preset paper_sim --seeds 5 (the learner on the rough simulator; speeds, falls, drift);
# 2. train --preset paper --seeds 5 (forward), then zero-shot turn_left / turn_right with the
#    paper's reward and the yaw rate over one gait cycle (task.yaw_rate_window=83, 0.5 s), and
#    with the 1-step difference for comparison. Results under $OUT (no checkpoints).
source benchmarks/gpu_env.sh
if [ -z "${SKIP_SIM:-}" ]; then
  s=$(date +%s)
  $cli train --preset paper_sim --seeds 5 --out /tmp/sim --no-video --no-progress 2>$out/err_sim.txt | tail -1 | tee $out/paper_sim_summary.json
  cp /tmp/sim/metrics.jsonl $out/paper_sim_metrics.jsonl; echo "[paper_sim wall $(( $(date +%s) - s )) s]"
fi
s=$(date +%s)
$cli train --preset paper --seeds 5 --out /tmp/fwd --no-video --no-progress 2>$out/err_fwd.txt | tail -1 | tee $out/paper_summary.json
cp /tmp/fwd/metrics.jsonl $out/paper_metrics.jsonl; echo "[paper wall $(( $(date +%s) - s )) s]"
for task in turn_left turn_right; do
  for w in 83 1; do
    $cli zero-shot --checkpoint /tmp/fwd --task $task --seeds 5 --episodes 1 --no-video --set task.yaw_rate_window=$w \
      --out /tmp/zs_${task}_$w 2>>$out/err_zs.txt | tail -1
    mkdir -p $out/zs_${task}_w$w; cp /tmp/zs_${task}_$w/{metrics.jsonl,summary.json,xy.png} $out/zs_${task}_w$w/ 2>/dev/null
  done
done
true
