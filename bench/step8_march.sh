#!/usr/bin/env bash
# Step 8, items 4–6 (BENCHMARKS.md "Step cap, refined hits, domain boundary"): what the wall
# search (issue 12 item 5) and hit refinement (item 4) cost in queries per pixel on the
# tangle-cube at the step-1 table's camera (1080², azimuth 30°, elevation 20°), every mode,
# and how many rays the step cap stops (item 6b) with the default cap and with a tiny one.
#
#     bench/step8_march.sh NIF [SIZE]
#
# NIF: this branch's `nif` (cargo build --profile ci -p nif-cli: target/ci/nif). CPU backend,
# deterministic: the counts do not depend on the machine, so one run is enough.
set -euo pipefail
nif=$(realpath "$1")
size=${2:-1080x1080}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
qpp() {
    python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print("%.2f %d %d" % (s["queries_per_pixel"], s["hits"], s["capped"]))' "$1"
}
echo "| mode | wall search 0, refine 0 | wall search 2 (default) | + refine 1 | + refine 2 | hits (default) | capped (default) | capped at --max-steps 16 |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
for m in baseline adaptive lod combined; do
    row="| $m"
    for args in "--wall-search 0" "" "--refine-iterations 1" "--refine-iterations 2"; do
        # shellcheck disable=SC2086
        "$nif" render --quiet --scene tangle --mode "$m" --backend cpu --size "$size" $args \
            -o "$work/t.png" --stats-json "$work/s.json" 2>/dev/null
        read -r q h c < <(qpp "$work/s.json")
        row="$row | $q"
        [ -z "$args" ] && { hits=$h; capped=$c; }
    done
    "$nif" render --quiet --scene tangle --mode "$m" --backend cpu --size "$size" --max-steps 16 \
        -o "$work/t.png" --stats-json "$work/s.json" 2>/dev/null
    read -r _ _ tiny < <(qpp "$work/s.json")
    echo "$row | $hits | $capped | $tiny |"
done
