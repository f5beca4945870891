#!/usr/bin/env bash
# Step 8 — mesh δ (BENCHMARKS.md): the marching step δ of unstructured meshes before (the 0.1
# percentile of every edge) and after (the volume-weighted 1st percentile of each cell's shortest
# edge), the queries per pixel of `baseline` and `combined` at 128² with each, and the hits that
# `baseline` loses with each against an exhaustive march at a tenth of the smaller step.
#
#     bench/mesh_delta.sh OLD_NIF NEW_NIF [WORK_DIR]
#
# OLD_NIF: a `nif` built before the change (main), used only for its δ (`compress --steps 1`).
# NEW_NIF: this branch's `nif` (cargo build --profile ci -p nif-cli: target/ci/nif). Every render
# uses one network per mesh, trained by NEW_NIF; only the step stored in the .nif differs
# (bench/mesh_delta.py set-delta), so the images differ by δ alone. CPU backend, deterministic:
# query counts and masks do not depend on the machine. Environment: CAMERAS (azimuths, default
# "30 120 210 300"), STEPS (training steps, default 300), N (lattice of the generated meshes, 30).
set -euo pipefail
old=$(realpath "$1")
new=$(realpath "$2")
work=${3:-$(mktemp -d)}
here=$(cd "$(dirname "$0")" && pwd)
data=$(cd "$here/../../shared/data" 2>/dev/null && pwd || echo /work/shared/data)
cameras=${CAMERAS:-30 120 210 300}
steps=${STEPS:-300}
n=${N:-30}
mkdir -p "$work"
cd "$work"

python3 "$here/gen_tets.py" "$n" "tets$n.vtu" >/dev/null
python3 "$here/gen_tets.py" "$n" "graded$n.vtu" --grade 2 >/dev/null

delta() { "$1" info --json "$2" | python3 -c 'import json,sys; print(json.load(sys.stdin)["step_delta"])'; }
stat() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))[sys.argv[2]])" "$1" "$2"; }

echo "| mesh | cells | δ old | δ new | new/old | az | baseline q/px, old δ → new δ | combined q/px, old δ → new δ | hits lost vs δ_ref: baseline, old δ | baseline, new δ | combined, new δ | δ_ref |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
for spec in "disk_out_ref:$data/disk_out_ref.vtu:Temp" "tets$n:tets$n.vtu:f" "graded$n:graded$n.vtu:f"; do
	IFS=: read -r name file field <<<"$spec"
	"$new" compress "$file" --field "$field" --steps "$steps" --sdf-samples 20000 --threads 2 \
		--seed 0 -o "$name.nif" -q
	"$old" compress "$file" --field "$field" --steps 1 --sdf-samples 2000 --threads 2 \
		-o "$name-oldbin.nif" -q
	d_new=$(delta "$new" "$name.nif")
	d_old=$(delta "$new" "$name-oldbin.nif")
	d_ref=$(python3 -c "print(min($d_old, $d_new) / 10)")
	python3 "$here/mesh_delta.py" set-delta "$name.nif" "$name-olddelta.nif" "$d_old"
	python3 "$here/mesh_delta.py" set-delta "$name.nif" "$name-ref.nif" "$d_ref"
	cells=$(python3 -c "import re,sys; print(re.search(rb'NumberOfCells=\"(\d+)\"', open(sys.argv[1],'rb').read(4096)).group(1).decode())" "$file")
	for az in $cameras; do
		r() { "$new" render --scene "$1" --size 128x128 --azimuth "$az" --backend cpu --mode "$2" \
			-o "$3.png" --stats-json "$3.json" -q; }
		r "$name-olddelta.nif" baseline "$name-$az-bo"
		r "$name.nif" baseline "$name-$az-bn"
		r "$name-olddelta.nif" combined "$name-$az-co"
		r "$name.nif" combined "$name-$az-cn"
		r "$name-ref.nif" baseline "$name-$az-ref"
		q() { printf '%.1f' "$(stat "$1.json" queries_per_pixel)"; }
		lost() { python3 "$here/mesh_delta.py" lost "$1.png" "$name-$az-ref.png"; }
		echo "| $name | $cells | $d_old | $d_new | $(python3 -c "print(f'{$d_new / $d_old:.2f}')") | $az" \
			"| $(q "$name-$az-bo") → $(q "$name-$az-bn") | $(q "$name-$az-co") → $(q "$name-$az-cn")" \
			"| $(lost "$name-$az-bo") | $(lost "$name-$az-bn") | $(lost "$name-$az-cn") | $d_ref |"
	done
done
