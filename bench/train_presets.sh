#!/usr/bin/env bash
# PSNR against seconds of training for the value network's presets and the sweeps behind the
# default (batch, peak rate, schedule, step budget, depth), one JSON line per run.
#
#   bench/train_presets.sh [DATA.vti] [quick|full]     (default ../shared/data/hydrogen.vti, quick)
#   env: THREADS=2 RATIO=50
#
# quick: the paper preset, the default preset, and the default at 1/4, 1/2 and 2× its steps
# (about a minute on 2 cores). full adds the batch, rate, schedule and depth sweeps (~10 minutes).
# Timings on a shared machine vary; compare runs made together, and PSNR, which does not vary.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA=${1:-../shared/data/hydrogen.vti}
MODE=${2:-quick}
THREADS=${THREADS:-2}
RATIO=${RATIO:-50}

cargo build --quiet --release -p nif-train --example train_bench
bin="${CARGO_TARGET_DIR:-target}/release/examples/train_bench"
run() { "$bin" --data "$DATA" --ratio "$RATIO" --threads "$THREADS" "$@"; }

run --preset paper
run --preset default
for steps in 5000 10000 40000; do run --steps "$steps"; done
[ "$MODE" = full ] || exit 0

# batch at equal samples (2.56 M), rate scaled with √batch
run --batch 128 --steps 20000 --lr 3.5e-4
run --batch 512 --steps 5000 --lr 7e-4
run --batch 1024 --steps 2500 --lr 1e-3
# peak rate and schedule at the default batch
for lr in 3e-4 7e-4 1e-3; do run --steps 10000 --lr "$lr"; done
run --steps 10000 --half-life-steps 2500
run --steps 10000 --half-life-steps 3333
# depth at equal parameters, for several budgets
for ratio in 20 50 200 500; do
  for blocks in 1 2 3 4 6; do
    "$bin" --data "$DATA" --threads "$THREADS" --ratio "$ratio" --blocks "$blocks" --steps 10000
  done
done
