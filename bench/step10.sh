#!/usr/bin/env bash
# Step 10's tables (BENCHMARKS.md, "Step 10") in one run. Usage: bench/step10.sh [OUT] [OLD_NIF]
#   OUT      where the JSON and images go (default bench-out/step10)
#   OLD_NIF  the build before step 10, for the demo comparison (default /work/bin/nif-head)
set -euo pipefail
out=${1:-bench-out/step10}
old=${2:-/work/bin/nif-head}
data=${DATA:-../shared/data}
mkdir -p "$out"
cargo build --profile ci -p nif-cli -p nif-train --example quantise_bench
nif=target/ci/nif

echo "## one float network quantised every way (hydrogen, γ 50, L = 10)"
target/ci/examples/quantise_bench "$data/hydrogen.vti" --ratio 50 --steps 20000 \
  --bits 8,6,5,4 --fine-tune 0,500,2000 | tee "$out/quantise-bench.jsonl"
target/ci/examples/quantise_bench "$data/hydrogen.vti" --ratio 50 --steps 20000 \
  --bits 8,6,4 --fine-tune 2000 --first | tee "$out/quantise-bench-first.jsonl"

echo "## nif compress at equal stored bytes, by bits"
python3 bench/quantise.py --nif "$nif" --data "$data" --out "$out/q" --bits 32,8,6,16 \
  --fine-tune 2000 --byte-ratios 400,200,100

echo "## sizing by target"
for p in 50; do
  "$nif" compress "$data/hydrogen.vti" --psnr "$p" -o "$out/psnr$p.nif" --json > "$out/psnr$p.json"
  python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(sys.argv[2], {k: s[k] for k in ['psnr_db','file_bytes','byte_ratio','bits','value_parameters','target_met','seconds']}, len(s['search']), 'trials')" "$out/psnr$p.json" "--psnr $p"
done

echo "## the demo's picture against the analytic scene"
python3 bench/demo_smoothness.py --out "$out/demo" "$old" "$nif"
