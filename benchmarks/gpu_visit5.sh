#!/usr/bin/env bash
# GPU visit for issues 15 and 16 (2026-12-13, fifth session). Carry .whl. `bash benchmarks/gpu_visit5.sh A|B|C`.
# A (issue 15, then 16 item 3 on the ideal simulator):
#   one plan / 128 plans through the XLA and the fused rollouts side by side (float32, bfloat16);
#   the fused plan's parts (one iteration; one kernel program of 16 samples);
#   train --preset paper --seeds 5 with the fused planner (wall time, speeds and falls: the
#   closed-loop check), the bfloat16 open-loop error on its models, zero-shot forward through
#   them with float32 vs bfloat16 products, and zero-shot turn_left / turn_right with the
#   paper's reward and the yaw rate over one gait cycle (83 steps) and over 1 step.
# B (issue 16 item 2): the Fig. 6 learning sweep under paper_sim (base, n = 1, n = 5, sync, no TG;
#   5 seeds), its Fig. 6b open-loop errors, and Table 1's horizon row through its base models.
# C (issue 15 item 1): bench protocol at 64 seeds, the XLA and the fused planner.
# D: small (see below).
# E (issue 16 item 3, ideal simulator): forward-trained paper seeds, zero-shot turning (see below).
# Rows and archives under $OUT (at most 8 files come back).
source benchmarks/gpu_env.sh
t() { local s=$(date +%s); "$@"; echo "[wall $(( $(date +%s) - s )) s: ${*:1:8}]"; }
zs() {  # zs CHECKPOINT TASK NAME [--set ...]: one zero-shot episode per seed, 5 seeds
  local ck=$1 task=$2 name=$3; shift 3
  t $cli zero-shot --checkpoint $ck --task $task --seeds 5 --no-video --out /tmp/$name "$@" 2>>$out/err_zs.txt | tail -2
  mkdir -p ${zsdir:-$out}/$name; cp /tmp/$name/{metrics.jsonl,summary.json,xy.png} ${zsdir:-$out}/$name/ 2>/dev/null
}
case "${1:-A}" in
A)
  t $cli bench plan --seeds 1,128 --repeats 20 --rollout xla,fused,fused-bf16 --json 2>$out/err.txt | tee -a $out/fused.jsonl
  t $cli bench plan --seeds 1 --repeats 20 --rollout xla,fused --set cem.iterations=1 --json 2>>$out/err.txt | tee -a $out/fused.jsonl
  t $cli bench plan --seeds 1 --repeats 20 --rollout fused --set cem.iterations=1 --set cem.population=16 --json 2>>$out/err.txt | tee -a $out/fused.jsonl
  t $cli bench plan --seeds 1,128 --repeats 20 --rollout fused --set cem.fused_block=32 --json 2>>$out/err.txt | tee -a $out/fused.jsonl
  tail -3 $out/err.txt
  t $cli train --preset paper --seeds 5 --set cem.rollout=fused --out /tmp/fwd --no-video --no-progress 2>$out/err_fwd.txt | tail -1 | tee $out/paper_fused_summary.json
  cp /tmp/fwd/metrics.jsonl $out/paper_fused_metrics.jsonl; tail -3 $out/err_fwd.txt
  t python3 benchmarks/fused_error.py /tmp/fwd | tee -a $out/fused.jsonl
  zs /tmp/fwd forward zs_forward_f32
  zs /tmp/fwd forward zs_forward_bf16 --set cem.fused_dtype=bfloat16
  for task in turn_left turn_right; do
    for w in 83 1; do zs /tmp/fwd $task zs_${task}_w$w --set task.yaw_rate_window=$w; done
  done
  ;;
B)
  t timeout 430 $cli sweep --kind learning --preset paper_sim --set cem.rollout=fused --each --grid n=1,5 --grid mode=sync --grid tg=false \
    --seeds 5 --out /tmp/f6 --no-progress 2>$out/err_f6.txt | tail -30
  tar -C /tmp -czf $out/fig6_sim.tgz --exclude=checkpoints --exclude='*.npz' f6; tail -3 $out/err_f6.txt
  ck=/tmp/f6/runs/group0  # its first 5 runs are the base (paper_sim) setting's seeds
  t $cli sweep --kind planner --checkpoint $ck --grid horizon=50,75,100 --seeds 5 --episodes 3 --out /tmp/t1h \
    --no-progress 2>$out/err_t1.txt | tail -10
  tar -C /tmp -czf $out/table1_horizon_sim.tgz --exclude='*.npz' t1h; tail -3 $out/err_t1.txt
  for task in turn_left turn_right; do zs $ck $task zs_sim_${task}_w83 --set task.yaw_rate_window=83; done
  tar -C $out -czf $out/zs_sim.tgz zs_sim_turn_left_w83 zs_sim_turn_right_w83 && rm -rf $out/zs_sim_turn_*
  ;;
C)  # `C xla` / `C fused` split it over two calls (each ~370 s)
  for r in ${2:-xla fused}; do
    t $cli bench protocol --preset paper --seeds 64 --set cem.rollout=$r --dir /tmp/bp 2>>$out/err_bp.txt | tee -a $out/budget_64.jsonl
  done
  tail -3 $out/err_bp.txt
  ;;
E)  # issue 16 item 3 on the ideal simulator at paper sizes (visit A's files were lost): forward-trained
    # seeds, zero-shot turning with the paper's weight over one gait cycle, then a 10x heavier term
  t $cli train --preset paper --seeds 5 --set cem.rollout=fused --out /tmp/fwd --no-video --no-progress 2>$out/err_fwd.txt | tail -1
  cp /tmp/fwd/metrics.jsonl $out/paper_fused_metrics.jsonl; tail -3 $out/err_fwd.txt
  zsdir=/tmp/zs_ideal; mkdir -p $zsdir  # archived after each episode batch: a timeout keeps what ran
  for task in turn_left turn_right; do zs /tmp/fwd $task zs_${task}_w83 --set task.yaw_rate_window=83; tar -C /tmp -czf $out/zs_ideal.tgz zs_ideal; done
  for w in 25 75; do zs /tmp/fwd turn_left zs_turn_left_w${w}_x10 --set task.yaw_rate_window=$w --set task.yaw_rate_weight=0.01; tar -C /tmp -czf $out/zs_ideal.tgz zs_ideal; done
  ;;
D)  # small: one kernel program's latency, 64 plans, the rough simulator's step cost at the sweep's batches
  t $cli bench plan --seeds 1 --repeats 20 --rollout xla,fused --set cem.iterations=1 --set cem.population=16 --set cem.elites=4 --json 2>$out/err.txt | tee -a $out/small.jsonl
  t $cli bench plan --seeds 64 --repeats 10 --rollout xla,fused,fused-bf16 --json 2>>$out/err.txt | tee -a $out/small.jsonl
  t $cli bench step --envs 15,75 --steps 100 --json 2>>$out/err.txt | tee -a $out/small.jsonl
  t $cli bench step --preset paper_sim --envs 15,75 --steps 100 --json 2>>$out/err.txt | tee -a $out/small.jsonl
  ;;
esac
true
