#!/bin/bash
# Runs every fuzz target, each for 10^7 executions or 30 minutes, whichever comes first.
# Usage: [FUZZ_SECONDS=S] [FUZZ_JOBS=N] fuzz/run_all.sh [TARGET...]
#   FUZZ_SECONDS caps each target's time (default 1800);
#   FUZZ_JOBS runs N targets at a time (default 1: one process at a time, the machine is shared).
# Every target is built once (`cargo fuzz build -O`), then the binaries run directly: two
# `cargo fuzz run`s at once can each wait forever on a lock the other holds.
# Working corpora grow in fuzz/corpus-work/<target> (seeded from fuzz/seeds, fuzz/corpus and
# fuzz/regressions); logs in fuzz/logs/<target>.log; crashes in fuzz/artifacts/<target>/.
set -u
cd "$(dirname "$0")"
targets=(${*:-nif_file npy raw obj vtk_legacy vti vtu})
secs=${FUZZ_SECONDS:-1800}
jobs=${FUZZ_JOBS:-1}
mkdir -p logs
cargo +nightly fuzz build -O > logs/build.log 2>&1 || {
  echo "fuzz build failed: see fuzz/logs/build.log" >&2
  exit 1
}
bin=target/x86_64-unknown-linux-gnu/release
run_one() {
  local t=$1
  mkdir -p corpus-work/$t artifacts/$t
  local seeds=(seeds/$t)
  [ -d corpus/$t ] && seeds+=(corpus/$t)
  [ -d regressions/$t ] && seeds+=(regressions/$t)
  "$bin/$t" corpus-work/$t "${seeds[@]}" \
    -runs=10000000 -max_total_time=$secs -rss_limit_mb=2048 -malloc_limit_mb=512 \
    -max_len=65536 -timeout=10 -print_final_stats=1 -artifact_prefix=artifacts/$t/ \
    > logs/$t.log 2>&1
  echo "$t exit $? $(date -u +%FT%TZ)" >> logs/summary.txt
}
# Target i runs in lane i mod FUZZ_JOBS, the lanes side by side.
for ((lane = 0; lane < jobs; lane++)); do
  (
    for ((i = lane; i < ${#targets[@]}; i += jobs)); do
      run_one "${targets[$i]}"
    done
  ) &
done
wait
