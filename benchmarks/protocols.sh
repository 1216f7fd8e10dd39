#!/usr/bin/env bash
# The paper protocol's figures on a GPU, the previous path beside the new one: `bash
# benchmarks/protocols.sh SEEDS...` (or the case protocols:SEEDS of benchmarks/gpu.sh, which sets
# up the host first; SEEDS e.g. 5 or 64). For each seed count, `bench protocol --preset paper` runs
#   old: the fastest path on MJX's JAX physics (--set sim.impl=jax, cem.rollout=fused_sample with
#        bfloat16 products, the step loss);
#   new: the same with MuJoCo Warp's physics where warp-lang is installed (sim.impl=warp; else the
#        JAX path, said in the log), the one option measured faster on the card (the fused loss
#        kernels and the whole-plan kernel are slower there: docs/BENCHMARKS.md);
# each in a process of its own with an empty compilation cache (cold), then again on the cache it
# filled (warm). Rows: $OUT/protocol-SEEDS-{old,new}-{cold,warm}.jsonl (the phases' breakdown:
# compile, exploration, training, collection split into planning and simulation, host I/O; the
# learning curve over seeds and the last episode's speeds and falls); a table last.
# Overrides: PY (python3), PRESET (paper), OLD_SET / NEW_SET (extra --set items), LIMIT (each run's timeout, 560 s).
set -uo pipefail
out=${OUT:-/tmp/out}; mkdir -p "$out"
py=${PY:-python3}
planner="--set cem.rollout=fused_sample --set cem.fused_dtype=bfloat16"
impl=jax; $py -c "import warp" 2>/dev/null && impl=warp
echo "physics of the new path: $impl"
rows=()
for seeds in "$@"; do
  for path in old new; do
    if [ $path = old ]; then sets="$planner --set sim.impl=jax ${OLD_SET:-}"; else
      sets="$planner --set sim.impl=$impl ${NEW_SET:-}"; fi
    cache=$(mktemp -d /tmp/jaxcache-XXXX)
    for temp in cold warm; do
      name=protocol-$seeds-$path-$temp
      JAX_COMPILATION_CACHE_DIR=$cache timeout ${LIMIT:-560} $py -m mjx_mbrl.cli bench protocol --preset ${PRESET:-paper} \
        --seeds $seeds $sets --dir /tmp/bench_$name > "$out/$name.jsonl" 2> "$out/$name.err"
      rc=$?
      rows+=("$($py -c "import json,sys; r=json.loads(open(sys.argv[1]).read() or '{}'); s=r.get('last_episode',{}).get('speed',[0]);
print(f\"{sys.argv[2]:<26} rc {sys.argv[3]}  wall {r.get('wall_s','-')} s  train {r.get('train',{}).get('total_s','-')} s  collect {r.get('collect',{}).get('total_s','-')} s  last speed {min(s):.3f}-{max(s):.3f}  falls {sum(r.get('last_episode',{}).get('fell',[]))}\")" \
        "$out/$name.jsonl" $name $rc 2>/dev/null || echo "$name rc $rc")")
      [ $rc -eq 0 ] || tail -n 3 "$out/$name.err" | cut -c1-300
    done
  done
done
printf '%s\n' "${rows[@]}"
