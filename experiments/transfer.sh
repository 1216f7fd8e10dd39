#!/usr/bin/env bash
# Transfer measurements on the CPU: MJX-trained seeds driven zero-shot on PyBullet
# (virtual and wall clock), then adapted there. `bash experiments/transfer.sh MJX_RUN OUT [SEEDS] [OPTION]`
# MJX_RUN: a `train --seeds K` folder (K >= SEEDS); OUT gets zeroshot.jsonl (one JSON per drive) and a
# folder per adapted seed. OPTION (default prior36): prior36 = the zero-shot drives, then the MJX run's
# 36 episodes in a 45-episode buffer beside the robot's; drives = the zero-shot drives alone;
# prior36_lr3e-4 = the adaptation at a 3x lower learning rate; last = prior36 retraining only the
# model's output layer (model.finetune=last); w025 = prior36 with the prior's episodes drawn at a
# quarter of the weight of the robot's (model.prior_weight=0.25; w05 0.5, w01 0.1); w025_epr1 = w025
# retraining after every PyBullet episode (loop.episodes_per_round=1: the prior plans only the first); prior12 = only the prior's newest
# 12 episodes beside the robot's 9. PRESET (default laptop): the adaptation's preset, of the MJX run's model shape.
set -uo pipefail
mjx=$1; out=$2; seeds=${3:-5}; option=${4:-prior36}
cli=${CLI:-.venv/bin/mjx-mbrl}
mkdir -p $out
if [ "$option" = prior36 ] || [ "$option" = drives ]; then
  for k in $(seq 0 $((seeds - 1))); do
    for clock in --virtual ""; do
      $cli drive --checkpoint $mjx --run $k --seed $k --robot pybullet $clock 2>>$out/err.txt \
        | grep '^{' | tail -1 | python3 -c "import json,sys; r=json.load(sys.stdin); r['run']=$k; print(json.dumps(r))" \
        >> $out/zeroshot.jsonl
    done
  done
fi
[ "$option" = drives ] && exit 0
prior=36; extra=()
case "$option" in
  prior36) ;;
  prior36_lr3e-4) extra=(--set model.learning_rate=3e-4) ;;
  last) extra=(--set model.finetune=last) ;;
  w0*_epr1) w=${option%_epr1}; extra=(--set model.prior_weight=0.${w#w0} --set loop.episodes_per_round=1) ;;
  w0*) extra=(--set model.prior_weight=0.${option#w0}) ;;  # w025: 0.25, w05: 0.5, w01: 0.1
  prior12) prior=12 ;;
  *) echo "transfer.sh: unknown option $option" >&2; exit 2 ;;
esac
for k in $(seq 0 $((seeds - 1))); do
  s=$(date +%s)
  $cli train --robot pybullet --preset ${PRESET:-laptop} --init-from $mjx --init-run $k --prior-episodes $prior --seed $k \
    --set buffer.capacity=$((prior + 9)) --set explore.episodes=0 --set loop.total_episodes=9 "${extra[@]}" \
    --out $out/${option}_$k --no-video --no-progress 2>>$out/err.txt | tail -1
  echo "[$option seed $k: $(( $(date +%s) - s )) s]"
done
