#!/usr/bin/env bash
# Step 7, WGSL: the wgpu backend before (the previous build, nif-head) and after (this tree) on
# lavapipe, in one run — the tables of BENCHMARKS.md, "The networks with full lanes in WGSL".
#
#   bench/wgpu_lanes.sh
#   env: OLD=/work/bin/nif-head NEW=target/ci/nif DATA=/work/bench-data CAMERAS=8 ROUNDS=2
#        SIZES="256 512" SCENES="tangle demo hydrogen-g50 hydrogen-g200 disk-g50 blobs128-g50"
#        FIRST_SCENES="$SCENES" CPU_SIZES=512
#        OUT=target/bench/wgpu_lanes WGPU_ADAPTER_NAME=llvmpipe
#
# Per size and scene, ROUNDS times: `nif bench --modes combined --backends wgpu` with the old and
# the new binary one after the other (A B A B …; the order alternates from scene to scene, so load
# drifts hit both); the table takes the median over rounds of each run's median frame. At
# CPU_SIZES also the old binary's CPU backend, once (the goal "faster than today's CPU backend"). The
# device's measured FMA peak (`Renderer::peak_gflops`, `cargo bench --bench gpu -- peak`) runs
# before and after; the table's % of peak is against the best of those. The first frame (adapter,
# pipeline build, one 64² frame) is timed on its own for both binaries, with Mesa's shader cache
# off, so it is the build a user's first `nif render` of a new network pays.
set -euo pipefail
cd "$(dirname "$0")/.."

OLD=${OLD:-/work/bin/nif-head}
NEW=${NEW:-target/ci/nif}
DATA=${DATA:-/work/bench-data}
CAMERAS=${CAMERAS:-8}
ROUNDS=${ROUNDS:-2}
CPU_SIZES=${CPU_SIZES:-512}
SIZES=${SIZES:-256 512}
SCENES=${SCENES:-tangle demo hydrogen-g50 hydrogen-g200 disk-g50 blobs128-g50}
FIRST_SCENES=${FIRST_SCENES-$SCENES}
OUT=${OUT:-target/bench/wgpu_lanes}
export WGPU_ADAPTER_NAME=${WGPU_ADAPTER_NAME:-llvmpipe}
mkdir -p "$OUT"

[ -x "$NEW" ] || cargo build --quiet --profile ci -p nif-cli --bin nif
cargo build --quiet --profile ci -p nif-render --bench gpu

scene_arg() { if [ "$1" = tangle ]; then echo tangle; else echo "$DATA/$1.nif"; fi; }
now() { date +%s.%N; }

peak() { cargo bench --quiet --profile ci -p nif-render --bench gpu -- peak 2>/dev/null | tee -a "$OUT/peak.txt"; }

: >"$OUT/peak.txt"
: >"$OUT/first_frame.txt"
peak

# The first frame, without Mesa's shader cache.
for scene in $FIRST_SCENES; do
  for tag in old new; do
    bin=$([ $tag = old ] && echo "$OLD" || echo "$NEW")
    t0=$(now)
    MESA_SHADER_CACHE_DISABLE=true "$bin" render --scene "$(scene_arg "$scene")" --size 64x64 \
      --backend wgpu -q -o "$OUT/first-$tag-$scene.png" 2>/dev/null
    t1=$(now)
    echo "$scene $tag $(awk "BEGIN { print $t1 - $t0 }")" | tee -a "$OUT/first_frame.txt"
  done
done

k=0
for size in $SIZES; do
  for scene in $SCENES; do
    for round in $(seq 1 "$ROUNDS"); do
      order="old new"
      [ $((k % 2)) = 1 ] && order="new old"
      k=$((k + 1))
      for tag in $order; do
        bin=$([ $tag = old ] && echo "$OLD" || echo "$NEW")
        echo "== $tag wgpu $scene ${size}² round $round" >&2
        "$bin" bench --scene "$(scene_arg "$scene")" --cameras "$CAMERAS" --size "${size}x${size}" \
          --modes combined --backends wgpu --json "$OUT/$tag-wgpu-$scene-$size-r$round.json" >/dev/null
      done
    done
    if [[ " $CPU_SIZES " == *" $size "* ]]; then
      echo "== old cpu $scene ${size}²" >&2
      "$OLD" bench --scene "$(scene_arg "$scene")" --cameras "$CAMERAS" --size "${size}x${size}" \
        --modes combined --backends cpu --json "$OUT/old-cpu-$scene-$size-r1.json" >/dev/null
    fi
  done
done
peak

for scene in $SCENES; do
  if [ "$scene" != tangle ]; then
    "$NEW" info "$DATA/$scene.nif" | sed -n 's/^value network: \([0-9]*\) parameters.*/\1/p' \
      >"$OUT/params-$scene.txt"
  fi
done

python3 - "$OUT" "$SIZES" "$SCENES" <<'EOF'
import glob, json, os, re, sys
out, sizes, scenes = sys.argv[1], sys.argv[2].split(), sys.argv[3].split()
peaks = [float(m) for m in re.findall(r"peak: ([0-9.]+) GFLOP/s", open(f"{out}/peak.txt").read())]
peak = max(peaks) if peaks else float("nan")
dev = re.search(r"\[(.*)\]", open(f"{out}/peak.txt").read())
print(f"device: {dev.group(1) if dev else '?'}; measured FMA peak {peak:.1f} GFLOP/s "
      f"(best of {len(peaks)}: {', '.join(f'{p:.1f}' for p in peaks)})\n")
first = {}
for line in open(f"{out}/first_frame.txt"):
    s, tag, t = line.split()
    first[(s, tag)] = float(t)
def load(tag, backend, scene, size):
    # The run whose median frame is the median over rounds (the lower middle of an even count).
    runs = [json.load(open(p))[0]["modes"][0]
            for p in sorted(glob.glob(f"{out}/{tag}-{backend}-{scene}-{size}-r*.json"))]
    if not runs:
        return None
    runs.sort(key=lambda m: m["median_frame_seconds"])
    return runs[(len(runs) - 1) // 2]
def params(scene):
    p = f"{out}/params-{scene}.txt"
    return int(open(p).read().strip() or 0) if os.path.exists(p) else 0
print("| scene (value params) | size | before ms | after ms | speed-up | after Mq/s | "
      "before GFLOP/s | after GFLOP/s | after % of peak | value queries before / after / cpu | "
      "cpu (before) ms | after vs cpu |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|")
for size in sizes:
    for scene in scenes:
        o, n, c = load("old", "wgpu", scene, size), load("new", "wgpu", scene, size), load("old", "cpu", scene, size)
        if not (o and n):
            continue
        ms = lambda m: 1e3 * m["median_frame_seconds"]
        cpu = f"{ms(c):.0f}" if c else "–"
        vs = f"×{ms(c) / ms(n):.2f}" if c else "–"
        cq = f"{c['value_queries']}" if c else "–"
        P = params(scene)
        print(f"| {scene} ({P if P else 'analytic'}) | {size}² | {ms(o):.0f} | {ms(n):.0f} | "
              f"×{ms(o) / ms(n):.2f} | {n['queries_per_second'] / 1e6:.2f} | {o['gflops']:.2f} | "
              f"{n['gflops']:.2f} | {100 * n['gflops'] / peak:.1f} % | "
              f"{o['value_queries']} / {n['value_queries']} / {cq} | {cpu} | {vs} |")
print("\n| scene | first frame before s | after s |\n|---|---|---|")
for scene in [s for s in scenes if (s, "old") in first]:
    print(f"| {scene} | {first.get((scene, 'old'), float('nan')):.2f} | "
          f"{first.get((scene, 'new'), float('nan')):.2f} |")
EOF
