#!/usr/bin/env bash
# Step 8, item 3 — the cascade's fall-back, measured two ways (BENCHMARKS.md, "The cascade's
# fall-back"):
#  1. queries per pixel of every mode, OLD and NEW binaries side by side, 8 cameras at 128² on
#     the CPU (query counts are exact and machine-independent);
#  2. the decision's prediction against the measured cost, frame by frame
#     (`examples/cascade_decision.rs`).
# Usage: bench/cascade.sh OLD_NIF NEW_NIF [FILE.nif ...]   (defaults: /work/bench-data's files)
set -euo pipefail
old=${1:?old nif binary}; new=${2:?new nif binary}; shift 2
files=("$@")
if [ ${#files[@]} -eq 0 ]; then
    d=/work/bench-data
    files=("$d/hydrogen-g50.nif" "$d/disk-g50.nif" "$d/blobs128-g50.nif" "$d/demo.nif")
fi
for scene in tangle "${files[@]}"; do
    for bin in "$old" "$new"; do
        echo "== $scene  ($bin)"
        "$bin" bench --scene "$scene" --cameras 8 --size 128x128 --backends cpu | tail -4 | awk '{print $1, $2, $3}'
    done
done
cargo run --release -q -p nif-render --example cascade_decision -- "${files[@]}"
