#!/usr/bin/env bash
# Issue 35, section 2: the label-off MAPPO tuning candidates on wheel, one after another on one
# core (the other trains the QMIX study). Resumable: a finished run is skipped.
set -u
cd "$(dirname "$0")/../../.."
for c in "$@"; do
    .venv/bin/collab benchmark run "results/wheel/tuning/grid-$c.yaml" --out results/wheel/tuning/sweep \
        --executor local --no-progress
done
