#!/usr/bin/env bash
# Step 7 (issue 11), the CPU half: the value network's rate in the CPU backend, before and after.
#
# Builds this tree's `nif` in release, then runs it (B) against the build before wave 2 (A,
# $NIF_HEAD, default /work/bin/nif-head) interleaved A B A B …, $REPS rounds, on:
#   - `nif bench --backends cpu --modes combined --cameras $CAMERAS --size 512x512` per scene:
#     median frame time, value-network GFLOP/s, and (B only) the fraction of the measured peak;
#   - `nif render --backend cpu --mode combined --size 512x512` per scene: wall-clock seconds of the
#     whole command (load, render, PNG).
# Prints the median of each over the rounds and the ratio A/B (> 1: B is faster).
# Scenes: $SCENES (default: the demo network and hydrogen at γ 50, from /work/bench-data).
#
#   bench/cpu_mlp.sh                       # defaults: 3 rounds, 8 cameras
#   REPS=5 CAMERAS=1 bench/cpu_mlp.sh       # a busy machine: fewer cameras, more rounds
#   NIF_NEW=path/to/nif bench/cpu_mlp.sh    # a binary already built (skips the build)
set -euo pipefail

cd "$(dirname "$0")/.."
DATA=${DATA:-/work/bench-data}
NIF_HEAD=${NIF_HEAD:-/work/bin/nif-head}
REPS=${REPS:-3}
CAMERAS=${CAMERAS:-8}
SIZE=${SIZE:-512x512}
SCENES=${SCENES:-"$DATA/demo.nif $DATA/hydrogen-g50.nif"}

if [ -z "${NIF_NEW:-}" ]; then
  cargo build --release -p nif-cli >&2
  NIF_NEW=$PWD/target/release/nif
fi
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

for scene in $SCENES; do
  name=$(basename "$scene" .nif)
  for r in $(seq 1 "$REPS"); do
    for side in A B; do
      if [ "$side" = A ]; then bin=$NIF_HEAD; else bin=$NIF_NEW; fi
      "$bin" bench --scene "$scene" --backends cpu --modes combined --cameras "$CAMERAS" \
        --size "$SIZE" --json "$OUT/$name-bench-$side-$r.json" > /dev/null 2>&1
      t0=$(date +%s.%N)
      "$bin" render --scene "$scene" --backend cpu --mode combined --size "$SIZE" -q \
        -o "$OUT/$name-$side.png" > /dev/null 2>&1
      t1=$(date +%s.%N)
      echo "$t0 $t1" | awk '{print $2 - $1}' > "$OUT/$name-render-$side-$r.txt"
    done
  done
done

python3 - "$OUT" "$REPS" "$CAMERAS" "$SIZE" $SCENES <<'PY'
import json, statistics, sys, os
out, reps, cameras, size = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
print(f"CPU backend, combined, {size}, {cameras} cameras; medians of {reps} interleaved rounds "
      "(A = nif-head, B = this tree)")
print(f"{'scene':<16} {'':>2} {'frame ms':>10} {'GFLOP/s':>9} {'of peak':>8} {'render s':>9}")
for scene in sys.argv[5:]:
    name = os.path.basename(scene)[:-4]
    row = {}
    for side in "AB":
        frames, gf, frac, peak, render = [], [], [], [], []
        for r in range(1, reps + 1):
            rep = json.load(open(f"{out}/{name}-bench-{side}-{r}.json"))[0]
            m = rep["modes"][0]
            frames.append(m["median_frame_seconds"])
            gf.append(m["gflops"])
            if m.get("fraction_of_peak") is not None:
                frac.append(m["fraction_of_peak"])
                peak.append(rep["peak_gflops"])
            render.append(float(open(f"{out}/{name}-render-{side}-{r}.txt").read()))
        med = statistics.median
        row[side] = (med(frames), med(gf), med(frac) if frac else None, med(render),
                     med(peak) if peak else None)
        f, g, fr, rs, _ = row[side]
        frs = f"{100 * fr:.1f}%" if fr is not None else "—"
        print(f"{name:<16} {side:>2} {1e3 * f:>10.1f} {g:>9.2f} {frs:>8} {rs:>9.2f}")
    (fa, ga, _, ra, _), (fb, gb, _, rb, pb) = row["A"], row["B"]
    print(f"{name:<16} A/B frame ×{fa / fb:.2f}, GFLOP/s ×{gb / ga:.2f}, render ×{ra / rb:.2f}"
          + (f"; B's measured peak {pb:.0f} GFLOP/s" if pb else ""))
PY
