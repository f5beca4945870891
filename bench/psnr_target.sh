#!/usr/bin/env bash
# How close `nif compress --psnr GOAL` lands to the smallest file that meets GOAL: the search
# (with this build, and with OLD when given), then full trainings over a grid of sizes (--ratio)
# and bit widths at the Fourier L the search chose, and the smallest file among them that
# meets the goal. Prints one line per run and a summary.
#
#   bench/psnr_target.sh DATA GOAL [OLD_NIF]
#   NIF=target/release/nif RATIOS="140 160 …" BITS="4 5 6 8" THREADS=2
set -euo pipefail
data=${1:?usage: bench/psnr_target.sh DATA GOAL [OLD_NIF]}
goal=${2:?usage: bench/psnr_target.sh DATA GOAL [OLD_NIF]}
old=${3:-}
nif=${NIF:-target/release/nif}
ratios=${RATIOS:-"100 120 140 160 180 200 220 240 270 300 340 380 420 480"}
bits=${BITS:-"4 5 6 8"}
threads=${THREADS:-2}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
field() { python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(*[d.get(k) for k in sys.argv[2:]])" "$@"; }
search() { # name binary
  local t0=$SECONDS
  "$2" compress "$data" --psnr "$goal" --threads "$threads" --json -o "$out/$1.nif" >"$out/$1.json" 2>"$out/$1.err"
  echo "search $1: $(field "$out/$1.json" psnr_db bits value_parameters file_bytes fourier) ($((SECONDS - t0)) s)"
}
[ -n "$old" ] && search old "$old"
search new "$nif"
fourier=$(field "$out/new.json" fourier)
echo "sweep at L = $fourier: bits ratio parameters file_bytes psnr_db"
best=""
for b in $bits; do
  for r in $ratios; do
    "$nif" compress "$data" --ratio "$r" --bits "$b" --fourier "$fourier" --threads "$threads" \
      --json -o "$out/s.nif" >"$out/s.json" 2>/dev/null || continue
    read -r p f db < <(field "$out/s.json" value_parameters file_bytes psnr_db)
    echo "  $b $r $p $f $db"
    if python3 -c "import sys; sys.exit(0 if float('$db') >= float('$goal') else 1)"; then
      if [ -z "$best" ] || [ "$f" -lt "${best%% *}" ]; then best="$f $b $p $db"; fi
    fi
  done
done
echo "smallest file meeting $goal dB in the sweep: ${best:-none} (bytes bits parameters dB)"
if [ -n "$best" ]; then
  for s in old new; do
    [ -f "$out/$s.json" ] || continue
    read -r db f < <(field "$out/$s.json" psnr_db file_bytes)
    python3 -c "print('search $s: %+.2f dB from the goal, file %.3f x the smallest' % (float('$db') - float('$goal'), int('$f') / int('${best%% *}')))"
  done
fi
