#!/bin/bash
# Runs every fuzz target in turn, each for 10^7 executions or 30 minutes, whichever comes first,
# one process at a time (the machine is shared). Usage: [FUZZ_SECONDS=S] fuzz/run_all.sh [TARGET...]
# (FUZZ_SECONDS caps each target's time; default 1800).
# Working corpora grow in fuzz/corpus-work/<target> (seeded from fuzz/seeds, fuzz/corpus and
# fuzz/regressions);
# logs in fuzz/logs/<target>.log; crashes in fuzz/artifacts/<target>/.
set -u
cd "$(dirname "$0")"
targets=${*:-nif_file npy raw obj vtk_legacy vti vtu}
secs=${FUZZ_SECONDS:-1800}
mkdir -p logs
for t in $targets; do
  mkdir -p corpus-work/$t artifacts/$t
  seeds=(seeds/$t); [ -d corpus/$t ] && seeds+=(corpus/$t)
  [ -d regressions/$t ] && seeds+=(regressions/$t)
  cargo +nightly fuzz run -O $t corpus-work/$t "${seeds[@]}" -- \
    -runs=10000000 -max_total_time=$secs -rss_limit_mb=2048 -malloc_limit_mb=512 \
    -max_len=65536 -timeout=10 -print_final_stats=1 -artifact_prefix=artifacts/$t/ \
    > logs/$t.log 2>&1
  echo "$t exit $?" >> logs/summary.txt
done
