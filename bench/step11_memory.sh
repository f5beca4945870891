#!/bin/bash
# Step 11 (issue 15, item 5): peak resident memory of `nif compress` per sample, old binary
# against new, interleaved (A B A B), with the .nif outputs compared (tensors and metadata, with
# run times, and the file size and byte ratio that the times' printed length moves, stripped).
# Usage: bench/step11_memory.sh OLD_NIF NEW_NIF [GRID_SIDES...] [--tets N...]
#   defaults: grids 128 256 512, tetrahedral meshes n = 50 100 (n³ points: 10⁶ for n = 100).
# Needs python3 with numpy; writes into ${OUT:-target/bench/step11}. Prints one table row per run.
set -eu
old=$1; new=$2; shift 2
grids=(); tets=()
mode=grid
for a in "$@"; do
  if [ "$a" = --tets ]; then mode=tets; continue; fi
  if [ $mode = grid ]; then grids+=("$a"); else tets+=("$a"); fi
done
[ ${#grids[@]} -eq 0 ] && [ ${#tets[@]} -eq 0 ] && grids=(128 256 512) && tets=(50 100)
here=$(cd "$(dirname "$0")" && pwd)
out=${OUT:-target/bench/step11}
mkdir -p "$out"
cat > "$out/cmp.py" <<'PY'
import json, struct, sys
def load(p):
    b = open(p, 'rb').read(); n = struct.unpack('<Q', b[:8])[0]; h = json.loads(b[8:8 + n])
    meta = json.loads(h['__metadata__']['nif']); data = b[8 + n:]
    return meta, {k: data[v['data_offsets'][0]:v['data_offsets'][1]] for k, v in h.items() if k != '__metadata__'}
def strip(m):
    if isinstance(m, dict): return {k: strip(v) for k, v in m.items() if 'second' not in k and k not in ('created_by', 'file_bytes', 'byte_ratio')}
    if isinstance(m, list): return [strip(x) for x in m]
    return m
(a, ta), (b, tb) = load(sys.argv[1]), load(sys.argv[2])
print('identical' if ta == tb and strip(a) == strip(b) else 'DIFFERENT')
PY
peak() { # binary, count, args... → "KiB B/sample"
  local bin=$1 count=$2; shift 2
  /usr/bin/time -v "$bin" "$@" -q 2> "$out/time.log" > /dev/null
  local kib; kib=$(grep 'Maximum resident' "$out/time.log" | awk '{print $NF}')
  echo "$kib $(python3 -c "print(f'{$kib * 1024 / $count:.1f}')")"
}
echo "| input | samples | old peak KiB | old B/sample | new peak KiB | new B/sample | ratio | outputs |"
echo "|---|---|---|---|---|---|---|---|"
for n in "${grids[@]}"; do
  f="$out/g$n.npy"
  [ -f "$f" ] || python3 -c "
import numpy as np
n = $n
z, y, x = np.meshgrid(*[np.linspace(-1, 1, n, dtype=np.float32)] * 3, indexing='ij')
np.save('$f', (np.sin(3 * x) * np.cos(2 * y) + z * z).astype('<f4'))"
  count=$((n * n * n))
  args=(compress "$f" --steps 10 --ratio 50 --threads 2)
  read -r ok ob < <(peak "$old" $count "${args[@]}" -o "$out/old.nif")
  read -r nk nb < <(peak "$new" $count "${args[@]}" -o "$out/new.nif")
  same=$(python3 "$out/cmp.py" "$out/old.nif" "$out/new.nif")
  echo "| grid $n³ (.npy) | $count | $ok | $ob | $nk | $nb | $(python3 -c "print(f'{$ok / $nk:.2f}')") | $same |"
done
for n in "${tets[@]}"; do
  f="$out/tets$n.vtu"
  [ -f "$f" ] || python3 "$here/gen_tets.py" "$n" "$f" > /dev/null
  count=$((n * n * n))
  args=(compress "$f" --domain neural --steps 10 --sdf-samples 20000 --ratio 50 --threads 1)
  read -r ok ob < <(peak "$old" $count "${args[@]}" -o "$out/old.nif")
  read -r nk nb < <(peak "$new" $count "${args[@]}" -o "$out/new.nif")
  same=$(python3 "$out/cmp.py" "$out/old.nif" "$out/new.nif")
  echo "| tetrahedra, $count points (gen_tets.py $n) | $count | $ok | $ob | $nk | $nb | $(python3 -c "print(f'{$ok / $nk:.2f}')") | $same |"
done
