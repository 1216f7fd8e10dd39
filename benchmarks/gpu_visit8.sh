#!/usr/bin/env bash
# GPU visit for issue 28 (twelfth session, 2026-12-19). Carry .whl. `bash benchmarks/gpu_visit8.sh`:
# the MJX priors at paper sizes, `train --preset paper` and `--preset paper_sim`, 5 seeds each, for
# the zero-shot drives on PyBullet (which run on the CPU: pybullet has no Python 3.12 wheel). Each run
# folder comes back with its metrics and newest checkpoint only, as <name>.tgz split in 15 MiB parts
# (reassemble: cat <name>.tgz.* | tar -xz).
source benchmarks/gpu_env.sh
for p in paper paper_sim; do
  s=$(date +%s)
  timeout ${LIMIT:-270} $cli train --preset $p --seeds 5 --out /tmp/prior_$p --no-video --no-progress \
    >/tmp/prior_$p.out 2>/tmp/prior_$p.err
  echo "[$p rc $? wall $(( $(date +%s) - s )) s]"; tail -1 /tmp/prior_$p.out | cut -c1-400; tail -2 /tmp/prior_$p.err | cut -c1-300
  last=$(ls /tmp/prior_$p/checkpoints | sort -n | tail -1)
  tar -C /tmp -czf - prior_$p/metrics.jsonl prior_$p/checkpoints/$last | split -b 15M - $out/prior_$p.tgz.
done
ls -la $out; true
