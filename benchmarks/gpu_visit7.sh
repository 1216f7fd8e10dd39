#!/usr/bin/env bash
# GPU visit for issue 30 (walk in half the data), 2026-12-17, ninth session. Carry .whl.
# `bash benchmarks/gpu_visit7.sh A|A2|A3|B|B2|E|LT|S|S2|SS [SEEDS]`: learning runs of the paper preset with one lever
# changed each, SEEDS seeds (0..SEEDS-1, default 16), run side by side as separate processes on the
# one GPU (each run is latency-bound at 16 seeds). metrics.jsonl of each lever lands in
# $OUT/<lever>.jsonl, copied every 20 s so a run cut by the time limit still returns its episodes.
source benchmarks/gpu_env.sh
export XLA_PYTHON_CLIENT_PREALLOCATE=false
seeds=${2:-16}
lever() {  # lever NAME PRESET [--set ...]; resumes a run a cut call left on a still-warm machine
  local name=$1 preset=$2 resume=""; shift 2
  [ -d /tmp/l_$name/checkpoints ] && resume=--resume
  timeout ${LIMIT:-530} $cli train --preset $preset --seeds $seeds --out /tmp/l_$name --no-video --no-progress \
    $resume "$@" >/tmp/l_$name.out 2>/tmp/l_$name.err
  echo "[$name rc $? wall $(( $(date +%s) - t0 )) s]"; tail -2 /tmp/l_$name.err | cut -c1-300
}
# issue 30 on the rough simulator: the fast preset's levers (S) and the paper_sim preset itself (S2)
fast_sim() { lever fast_sim fast_sim; }
paper_sim() { lever paper_sim paper_sim; }
sync_out() { while true; do for d in /tmp/l_*/; do n=${d#/tmp/l_}; n=${n%/}
  [ -f $d/metrics.jsonl ] && cp $d/metrics.jsonl $out/$n.jsonl; done; sleep 20; done; }
t0=$(date +%s); sync_out & syncer=$!
case "${1:-A}" in
A)
  lever base paper & p1=$!
  lever epr1 paper --set loop.episodes_per_round=1 & p2=$!
  lever explore1 paper --set explore.episodes=1 & p3=$!
  lever epochs40 paper --set model.epochs=40 & p4=$!
  lever explore1_epr1 paper --set explore.episodes=1 --set loop.episodes_per_round=1 & p5=$!
  wait $p1 $p2 $p3 $p4 $p5
  ;;
A2)  # the short visit: three levers, the base being docs/results/paper64_h100 (same preset, 64 seeds)
  lever epr1 paper --set loop.episodes_per_round=1 & p1=$!
  lever explore1_epr1 paper --set explore.episodes=1 --set loop.episodes_per_round=1 & p2=$!
  lever epochs40 paper --set model.epochs=40 & p3=$!
  wait $p1 $p2 $p3
  ;;
A3)  # the ensemble (eleventh session): 5 members on the paper and fast presets, and fast with 2x training
  lever ens5 paper --set model.ensemble=5 & p1=$!
  lever fast_ens5 fast --set model.ensemble=5 & p2=$!
  lever fast_epochs40 fast --set model.epochs=40 & p3=$!
  wait $p1 $p2 $p3
  ;;
E)  # the ensemble on the fast preset (fifteenth session): 3 members, the laptop row that steepened the climb
  lever fast_ens3 fast --set model.ensemble=3 &
  wait $!
  ;;
LT)  # laptop sizes (the README default) on the card, 10 seeds a row: the ensemble's width against its members
  L="--set explore.episodes=1 --set loop.episodes_per_round=1"
  lever lt_base laptop & p1=$!
  lever lt_e1r1 laptop $L & p2=$!
  lever lt_ens3 laptop $L --set model.ensemble=3 & p3=$!
  lever lt_ens3h86 laptop $L --set model.ensemble=3 --set model.hidden=86 & p4=$!
  lever lt_base_ens3h86 laptop --set model.ensemble=3 --set model.hidden=86 & p5=$!
  lever lt_h768 laptop $L --set model.hidden=768 & p6=$!
  wait $p1 $p2 $p3 $p4 $p5 $p6
  ;;
B2)  # the fourteenth session's fast preset (no ensemble) and it with loss n = 10 side by side
  lever fast fast --set model.ensemble=1 & p1=$!
  lever fast_n10 fast --set model.ensemble=1 --set model.multi_step=10 & p2=$!
  wait $p1 $p2
  ;;
S)  # the fast preset's levers on the rough simulator (issue 30: "on paper_sim, report the same figures"); about
  # three calls of 560 s on one warm machine at 64 seeds (each resumes); its base is S2
  fast_sim &
  wait $!
  ;;
SS)  # S and S2 side by side on one card (eighteenth session: the two are latency-bound, so the pair costs
  # about one run's wall time); about three calls of 560 s on one warm machine at 64 seeds (each resumes)
  fast_sim & p1=$!
  paper_sim & p2=$!
  wait $p1 $p2
  ;;
S2)  # the paper_sim preset itself, the base of S (one call at 64 seeds, or two)
  paper_sim &
  wait $!
  ;;
B)
  shift 2; lever "${FAST_NAME:-fast}" "${FAST_PRESET:-fast}" "$@" &
  wait $!
  ;;
esac
kill $syncer; for d in /tmp/l_*/; do n=${d#/tmp/l_}; n=${n%/}; [ -f $d/metrics.jsonl ] && cp $d/metrics.jsonl $out/$n.jsonl; done
ls -la $out; true
