#!/usr/bin/env bash
# Training throughput of nif's value network against the peers a user would pick (TensorFlow/Keras,
# the paper's stack, and JAX), on the same data with the same architecture, batch, epochs, schedule
# and threads, in one run. Prints one JSON line per trainer, then the ratio of samples/s.
#
#   bench/train_throughput.sh [DATA.vti]          (default ../shared/data/hydrogen.vti)
#   env: THREADS=2 EPOCHS=4 BATCH=4096 RATIO=50 BLOCKS=8 PYTHON=python3 FRAMEWORKS="tf jax"
#
# The peers need a Python with tensorflow-cpu / jax, numpy and pyvista (see
# ../shared/bench/README.md); set PYTHON to that venv's interpreter. A peer that does not import
# is reported as skipped, never as a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

DATA=${1:-../shared/data/hydrogen.vti}
THREADS=${THREADS:-2}
EPOCHS=${EPOCHS:-4}
BATCH=${BATCH:-4096}
RATIO=${RATIO:-50}
BLOCKS=${BLOCKS:-8}
PYTHON=${PYTHON:-python3}
FRAMEWORKS=${FRAMEWORKS:-tf jax}
PEER=../shared/bench/peer_train.py

cargo build --quiet --release -p nif-train --example train_bench
nif_line=$("${CARGO_TARGET_DIR:-target}"/release/examples/train_bench --data "$DATA" --preset paper --blocks "$BLOCKS" \
  --epochs "$EPOCHS" --batch "$BATCH" --ratio "$RATIO" --threads "$THREADS")
echo "nif: $nif_line"
rate() { sed -n 's/.*"samples_per_s": *\([0-9.e+]*\).*/\1/p' <<<"$1"; }
nif_rate=$(rate "$nif_line")

for fw in $FRAMEWORKS; do
  module=$([ "$fw" = tf ] && echo tensorflow || echo jax)
  if ! "$PYTHON" -c "import $module, numpy, pyvista" 2>/dev/null; then
    echo "$fw: skipped ($PYTHON cannot import $module, numpy and pyvista)"
    continue
  fi
  if [ ! -f "$PEER" ]; then
    echo "$fw: skipped ($PEER not found)"
    continue
  fi
  peer_line=$("$PYTHON" "$PEER" "$DATA" --framework "$fw" --epochs "$EPOCHS" --batch "$BATCH" \
    --ratio "$RATIO" --blocks "$BLOCKS" --threads "$THREADS" 2>/dev/null | tail -n 1)
  echo "$fw: $peer_line"
  peer_rate=$(rate "$peer_line")
  awk -v a="$nif_rate" -v b="$peer_rate" -v fw="$fw" \
    'BEGIN { if (b > 0) printf "nif / %s samples/s: %.2f\n", fw, a / b }'
done
