#!/usr/bin/env bash
# Step 8 item 1 (issue 12), the data side: local Lipschitz bricks of 8³, 16³ and 32³ per scene,
# bytes added against queries saved. Reproduces BENCHMARKS.md "Local Lipschitz bounds (step 8,
# item 1)".
#
# For each scene (a .nif file and the dataset it was compressed from), the `bricks` example of
# nif-train measures the bricks at each size (the data's slopes and the network's sampled
# slopes, × the safety factor) and writes a copy of the file with them; then
#   - `nif eval --modes $MODES --cameras $CAMERAS --size $SIZE` on the file without and with each
#     size of bricks (datasets), or `nif bench --backends cpu` (the tangle: no dataset file):
#     queries per pixel per mode (counted exactly: machine-independent) and the image metrics
#     against the data's ground truth;
#   - the example's own figures: the query-ratio proxy and how much 8 times the network samples
#     raise a brick's sampled slope (what the safety factor must cover);
#   - nif-cli's ignored measurement `bricks_against_the_exhaustive_march`: the adaptive modes with
#     and without each file's bricks against the exhaustive δ/10 march of the same network
#     (missed + spurious pixels, queries per pixel), $CAMERAS cameras at 128².
# Scenes: the wave-2 inputs of /work/bench-data (made by /work/bin/nif-head) and neghip, which
# this script compresses (γ 50, 4,000 steps, no bricks) with this tree's nif.
#
#   bench/bricks.sh                        # everything, into target/bench-bricks
#   SIZES="8 16" CAMERAS=8 bench/bricks.sh
#   NIF=path/to/nif BRICKS=path/to/bricks bench/bricks.sh   # binaries already built
#   REPORT_ONLY=1 bench/bricks.sh          # the table again from the JSON in $OUT
set -euo pipefail

cd "$(dirname "$0")/.."
SHARED=${SHARED:-../shared/data}
DATA=${DATA:-/work/bench-data}
SIZES=${SIZES:-"8 16 32"}
CAMERAS=${CAMERAS:-4}
SIZE=${SIZE:-128x128}
MODES=${MODES:-baseline,adaptive,combined}
OUT=${OUT:-target/bench-bricks}

if [ -z "${NIF:-}" ]; then
  cargo build --release -p nif-cli >&2
  NIF=$PWD/target/release/nif
fi
if [ -z "${BRICKS:-}" ]; then
  cargo build --release -p nif-train --example bricks >&2
  BRICKS=$PWD/target/release/examples/bricks
fi
mkdir -p "$OUT"
if [ -z "${REPORT_ONLY:-}" ]; then
rm -f "$OUT"/*.jsonl "$OUT"/*-eval-*.json

if [ ! -f "$OUT/neghip-g50.nif" ]; then
  "$NIF" compress "$SHARED/neghip.vti" -o "$OUT/neghip-g50.nif" --ratio 50 --steps 4000 \
    --threads 1 --lipschitz-bricks 0 -q
fi

# name|source|file|field
SCENES=${SCENES:-"hydrogen-g50|$SHARED/hydrogen.vti|$DATA/hydrogen-g50.nif|
hydrogen-g200|$SHARED/hydrogen.vti|$DATA/hydrogen-g200.nif|
neghip-g50|$SHARED/neghip.vti|$OUT/neghip-g50.nif|
disk-g50|$SHARED/disk_out_ref.vtu|$DATA/disk-g50.nif|Temp
demo|tangle:64|$DATA/demo.nif|"}

while IFS='|' read -r name source file field; do
  [ -n "$name" ] || continue
  fieldarg=()
  [ -n "$field" ] && fieldarg=(--field "$field")
  # shellcheck disable=SC2086
  "$BRICKS" "$source" "$file" "$OUT" "${fieldarg[@]}" $SIZES > "$OUT/$name.jsonl"
  stem=$(basename "$file" .nif)
  for n in 0 $SIZES; do
    if [ "$n" = 0 ]; then f=$file; else f=$OUT/$stem-b$n.nif; fi
    if [ "${source#tangle:}" != "$source" ]; then
      "$NIF" bench --scene "$f" --backends cpu --modes "$MODES" --cameras "$CAMERAS" \
        --size "$SIZE" --json "$OUT/$name-eval-$n.json" > /dev/null
    else
      "$NIF" eval "$f" --source "$source" "${fieldarg[@]}" --modes "$MODES" \
        --cameras "$CAMERAS" --size "$SIZE" --json > "$OUT/$name-eval-$n.json"
    fi
  done
done <<< "$SCENES"
# Hits against the exhaustive δ/10 march of the same network, with and without the bricks.
files=$(ls "$PWD/$OUT"/*-b*.nif)
NIF_BRICKS_FILES="$files" NIF_BRICKS_CAMERAS=$CAMERAS cargo test --release -p nif-cli --lib \
  bricks_against_the_exhaustive_march -- --ignored --nocapture 2> /dev/null \
  | grep '^{' > "$OUT/exhaustive.jsonl"
fi

python3 - "$OUT" "$SIZES" "$MODES" <<'EOF'
import json, sys, glob, os
out, sizes, modes = sys.argv[1], sys.argv[2].split(), sys.argv[3].split(",")

def queries(path):
    """Queries per pixel per mode (and image IoU against the ground truth, where eval ran)."""
    d = json.load(open(path))
    if "modes" in d:
        return {m["mode"]: (m["queries_per_pixel"], m.get("image_iou")) for m in d["modes"]}
    # nif bench: one report per backend, each with its modes (hit pixels instead of an IoU).
    return {m["mode"]: (m["queries_per_pixel"], m["hits"]) for m in d[0]["modes"]}

cols = [m for m in modes if m != "baseline"]
print("| scene | bricks | bytes added (file) | " + " | ".join(f"{m} q/px (vs none)" for m in cols)
      + " | image IoU " + cols[0] + " | proxy | dense rise p99 / max (inside) | bricks below dense |")
print("|---|---|---|" + "---|" * len(cols) + "---|---|---|---|")
for jl in sorted(glob.glob(os.path.join(out, "*.jsonl"))):
    name = os.path.basename(jl)[:-6]
    if name == "exhaustive":
        continue
    rows = {str(json.loads(l)["per_axis"]): json.loads(l) for l in open(jl)}
    base = queries(os.path.join(out, f"{name}-eval-0.json"))
    b = base.get("baseline")
    first = True
    for n in ["0"] + sizes:
        q = queries(os.path.join(out, f"{name}-eval-{n}.json"))
        r = rows.get(n)
        added = "—" if r is None else f"{r['bytes_added']} ({r['file_bytes']})"
        cells = []
        for m in cols:
            v = q[m][0]
            cells.append(f"{v:.2f}" + ("" if n == "0" else f" ({100 * (v / base[m][0] - 1):+.1f} %)"))
        iou = q[cols[0]][1]
        iou = "—" if iou is None else (f"{iou} hits" if isinstance(iou, int) else f"{iou:.4f}")
        if r is None:
            extra = "1 | — | —"
        else:
            rise = r["dense_rise_inside_p50_p99_max"]
            extra = f"{r['query_ratio_proxy']:.3f} | {rise[1]:.2f} / {rise[2]:.2f} | {r['bricks_below_dense']} of {int(n) ** 3}"
        label = name + (f" (baseline {b[0]:.2f} q/px)" if first and b else "")
        first = False
        print(f"| {label} | {n}³ | {added} | " + " | ".join(cells) + f" | {iou} | {extra} |")

print()
print("| file | mode | reference hits | missed + spurious with bricks | without | q/px with | without |")
print("|---|---|---|---|---|---|---|")
path = os.path.join(out, "exhaustive.jsonl")
for l in (open(path) if os.path.exists(path) else []):
    d = json.loads(l)
    w, o = d["with_bricks"], d["without"]
    print(f"| {os.path.basename(d['file'])} | {d['mode']} | {d['reference_hits']} | "
          f"{w['missed'] + w['spurious']} | {o['missed'] + o['spurious']} | "
          f"{w['queries_per_pixel']:.2f} | {o['queries_per_pixel']:.2f} |")
EOF
