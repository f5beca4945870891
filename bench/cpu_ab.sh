#!/usr/bin/env bash
# Two `nif` builds side by side on the CPU backend: `nif render --backend cpu --mode combined`
# of each scene from 8 cameras (azimuths 0, 45, …, 315°, elevations alternating 20° and −25°) at
# each size, the builds alternating A B B A … camera by camera, $REPS rounds. Prints, per scene
# and size, the summed render seconds of the 8 frames (`--stats-json`'s `seconds`: the frame,
# not the process) as the median over rounds for A and B, the ratio A/B (> 1: B is faster),
# B's value-network GFLOP/s, and whether every image of B equals A's byte for byte.
#
#   bench/cpu_ab.sh OLD_NIF NEW_NIF [SCENE ...]
#   env: SIZES="256x256 512x512" REPS=3 RAYON_NUM_THREADS=…
#
# SCENE: `tangle` or a .nif file (default: the files of bench/device-inputs and the tangle).
set -euo pipefail
cd "$(dirname "$0")/.."
old=${1:?old nif binary}; new=${2:?new nif binary}; shift 2
scenes=("$@")
if [ ${#scenes[@]} -eq 0 ]; then
  scenes=(tangle bench/device-inputs/demo.nif bench/device-inputs/hydrogen-g50.nif
    bench/device-inputs/blobs128-g50.nif)
fi
SIZES=${SIZES:-256x256 512x512}
REPS=${REPS:-3}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

for scene in "${scenes[@]}"; do
  name=$(basename "$scene" .nif)
  for size in $SIZES; do
    for r in $(seq 1 "$REPS"); do
      for c in 0 1 2 3 4 5 6 7; do
        az=$((c * 45)); el=$(( c % 2 == 0 ? 20 : -25 ))
        order="A B"; if [ $(((r + c) % 2)) = 1 ]; then order="B A"; fi
        for side in $order; do
          if [ "$side" = A ]; then bin=$old; else bin=$new; fi
          "$bin" render --scene "$scene" --backend cpu --mode combined --size "$size" \
            --azimuth "$az" --elevation "$el" -q -o "$OUT/$name-$size-$c-$side.png" \
            --stats-json "$OUT/$name-$size-$r-$c-$side.json" > /dev/null ||
            { echo "$bin failed on $scene (above); an older build may not read this file" >&2; exit 1; }
        done
        if ! cmp -s "$OUT/$name-$size-$c-A.png" "$OUT/$name-$size-$c-B.png"; then
          touch "$OUT/$name-$size-differs"
        fi
      done
    done
  done
done

python3 - "$OUT" "$REPS" "$new" "$SIZES" "${scenes[@]}" <<'PY'
import json, os, statistics, subprocess, sys
out, reps, new, sizes, scenes = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4].split(), sys.argv[5:]
print(f"CPU backend, combined, 8 cameras per size, medians of {reps} rounds of the 8 frames' summed seconds")
print(f"{'scene':<16} {'size':>9} {'params':>7} {'A s':>8} {'B s':>8} {'A/B':>6} {'B GFLOP/s':>10} {'images':>8}")
for scene in scenes:
    name = os.path.basename(scene)[:-4] if scene.endswith(".nif") else scene
    params = 0
    if scene.endswith(".nif"):
        info = json.loads(subprocess.run([new, "info", scene, "--json"], capture_output=True, text=True).stdout or "{}")
        params = info.get("value_parameters", 0)
    for size in sizes:
        tot = {"A": [], "B": []}
        vq, secs = 0, 0.0
        for r in range(1, reps + 1):
            for side in "AB":
                s = 0.0
                for c in range(8):
                    d = json.load(open(f"{out}/{name}-{size}-{r}-{c}-{side}.json"))
                    s += d["seconds"]
                    if side == "B":
                        vq += d["value_queries"]; secs += d["seconds"]
                tot[side].append(s)
        a, b = statistics.median(tot["A"]), statistics.median(tot["B"])
        gf = 2 * params * vq / secs / 1e9 if params and secs else 0.0
        same = "differ" if os.path.exists(f"{out}/{name}-{size}-differs") else "equal"
        print(f"{name:<16} {size:>9} {params:>7} {a:>8.3f} {b:>8.3f} {a / b:>6.2f} {gf:>10.1f} {same:>8}")
PY
