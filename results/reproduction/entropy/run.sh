#!/bin/bash
# Issue 9, stage 6: structural entropy of each retrained MAPPO / C-MAPPO run's final policy and
# of a uniform random policy with the run's seed, 20 episodes of 100 steps each (the task's
# max_steps), NMI against the task's default labels. Only the timeline is kept, gzipped (the
# JSON copy and the per-run figure are dropped). Then summary.md and entropy_vs_return.png.
# usage: results/reproduction/entropy/run.sh SWEEP...   (the folders grid-*.yaml trained into)
set -euo pipefail
here=results/reproduction/entropy
keep_timeline() { gzip -nf "$1/timeline.csv"; rm -f "$1/timeline.json" "$1/entropy.png"; }
declare -A labels=([balance]=0,0,1,1 [discovery]=0,0,1,1,2)  # contiguous:2 and contiguous:3
for sweep in "$@"; do
  for run in "$sweep"/runs/*/*/; do
    id=$(basename "$(dirname "$run")")              # e.g. c-mappo_balance_s0_0895bfdf
    task=$(echo "$id" | cut -d_ -f2); seed=$(echo "$id" | cut -d_ -f3)
    out=$here/trained/$id
    [ -f "$out/timeline.csv.gz" ] && continue
    .venv/bin/collab evaluate "$run" --episodes 100
    mkdir -p "$out" && cp "$run/collab_eval.json" "$out/"
    .venv/bin/collab entropy "$run" --episodes 20 --steps 100 --seed "${seed#s}" \
      --labels "${labels[$task]}" --out "$out" --no-progress
    keep_timeline "$out"
    random=$here/random/${task}_$seed
    if [ ! -f "$random/timeline.csv.gz" ]; then
      .venv/bin/collab entropy --random --task "vmas/$task" --episodes 20 --steps 100 \
        --seed "${seed#s}" --labels "${labels[$task]}" --out "$random" --no-progress
      keep_timeline "$random"
    fi
  done
done
.venv/bin/python $here/summarise.py $here > $here/summary.md
