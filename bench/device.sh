#!/usr/bin/env bash
# The first numbers on a real GPU (issue 13, step 9): the cuda and wgpu backends held to the CPU
# reference, then `nif bench` with both side by side. The device machine has no Rust and no
# network, so the script has two halves:
#
#   bash bench/device.sh prepare   # here: builds, strips and packs everything into .device/
#   bash bench/device.sh run       # there: runs it, writes logs and JSON under $OUT
#
# `prepare` builds the release `nif` with `--features cuda` and the parity test executables
# (`cargo test --no-run`), strips them, copies them, the benchmark inputs (bench/device-inputs/)
# and the Vulkan loader's .deb (for wgpu on the NVIDIA Vulkan driver) into .device/, which it adds
# to the repository's .git/info/exclude, and checks the whole stays under 60 MiB.
#
# The device tool's call, from the checkout the session was started in, after `prepare` there:
#
#   run(command="bash bench/device.sh run", carry=[".device"], timeout_s=540)
#
# `run` finishes in under 8 minutes on a cold H100 (every step has its own time limit) and
# brings back $OUT/device.log (everything printed), $OUT/tests.log (the parity tests) and
# $OUT/bench.json (every report, by case). Record the tables in BENCHMARKS.md ("Step 9") with the
# device's name from the log.
#
# The cases, cuda and wgpu side by side, every mode:
#   tangle-paper  the paper's tangle configuration: a value network of 711 parameters and a
#                 neural SDF of 1,148 (bench/device-inputs/tangle-paper.nif, see its README),
#                 800² over 200 cameras (the paper's benchmark) and 1080²;
#   tangle        the analytic tangle-cube, 800²;
#   demo          the demo network (625 parameters), 800²;
#   hydrogen-g50  hydrogen at γ = 50 (4,985 parameters), 800²;
#   blobs128-g50  a 41,549-parameter network, 800².
set -euo pipefail
cd "$(dirname "$0")/.."

DEV=.device
INPUTS=bench/device-inputs
# The parity tests that run there: each backend against the CPU reference.
TESTS=(cuda_parity gpu_parity)

prepare() {
  local exclude
  exclude="$(git rev-parse --git-common-dir)/info/exclude"
  mkdir -p "$(dirname "$exclude")"
  grep -qx '/.device/' "$exclude" 2>/dev/null || echo '/.device/' >>"$exclude"
  rm -rf "$DEV"
  mkdir -p "$DEV/bin" "$DEV/inputs" "$DEV/gl"

  cargo build --release -p nif-cli --features cuda
  strip -o "$DEV/bin/nif" target/release/nif
  # The test executables, found by name in cargo's JSON messages.
  local args=() t exe
  for t in "${TESTS[@]}"; do args+=(--test "$t"); done
  cargo test --profile ci -p nif-render --features cuda "${args[@]}" --no-run \
    --message-format=json >"$DEV/build.json"
  for t in "${TESTS[@]}"; do
    exe=$(python3 - "$DEV/build.json" "$t" <<'EOF'
import json, sys
for line in open(sys.argv[1]):
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") \
            and m["target"]["name"] == sys.argv[2]:
        print(m["executable"])
EOF
)
    [ -n "$exe" ] || { echo "no executable for test $t" >&2; exit 1; }
    strip -o "$DEV/bin/$t" "$exe"
  done
  rm "$DEV/build.json"
  cp "$INPUTS"/*.nif "$DEV/inputs/"

  # The Vulkan loader, which the device image lacks (its driver brings the ICD), as the device
  # README says: amd64 packages from Debian's lists, whatever this machine's architecture.
  local o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64)
  mkdir -p /tmp/amd64/partial
  apt-get "${o[@]}" update -qq
  (cd "$DEV/gl" && apt-get "${o[@]}" download libvulkan1)

  local bytes
  bytes=$(du -sb "$DEV" | cut -f1)
  echo "prepared $DEV: $((bytes / 1024 / 1024)) MiB"
  du -sh "$DEV"/* "$DEV"/bin/*
  if [ "$bytes" -gt $((60 * 1024 * 1024)) ]; then
    echo "$DEV is over 60 MiB: the device tool carries at most 64 MiB with the tree" >&2
    exit 1
  fi
}

# `nif bench` of one case, both backends, at most `limit` seconds.
bench() {
  local name=$1 scene=$2 size=$3 cameras=$4 limit=$5
  shift 5
  echo "=== bench $name: $scene at $size, $cameras cameras (limit ${limit}s) ==="
  timeout "$limit" "$DEV/bin/nif" bench --scene "$scene" --size "$size" --cameras "$cameras" \
    --backends cuda,wgpu --json "$WORK/$name.json" "$@" ||
    echo "*** bench $name stopped (exit $?) ***"
}

run() {
  OUT=${OUT:-$DEV/out}
  mkdir -p "$OUT"
  WORK=$(mktemp -d)
  exec > >(tee "$OUT/device.log") 2>&1
  local started=$SECONDS
  # The Vulkan loader, where the image has none.
  if ! ldconfig -p | grep -q libvulkan.so.1; then
    for f in "$DEV"/gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  local icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  [ -f "$icd" ] && export VK_DRIVER_FILES=$icd
  export WGPU_BACKEND=vulkan WGPU_POWER_PREF=high
  # NVRTC: the toolkit's, when the loader's path lacks it (nif also looks there itself).
  if [ -z "${NIF_NVRTC_PATH:-}" ] && command -v nvcc >/dev/null; then
    export NIF_NVRTC_PATH
    NIF_NVRTC_PATH="$(dirname "$(dirname "$(command -v nvcc)")")/lib64"
  fi
  nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv || true
  nproc
  echo "NIF_NVRTC_PATH=${NIF_NVRTC_PATH:-unset} VK_DRIVER_FILES=${VK_DRIVER_FILES:-unset}"

  # The parity tests fail, not skip, without their device.
  export NIF_REQUIRE_CUDA=1 NIF_REQUIRE_GPU=1
  local t
  for t in "${TESTS[@]}"; do
    echo "=== $t ==="
    timeout 60 "$DEV/bin/$t" --test-threads 1 2>&1 | tee -a "$OUT/tests.log" ||
      echo "*** $t failed or stopped (exit ${PIPESTATUS[0]}) ***" | tee -a "$OUT/tests.log"
  done

  local i=$DEV/inputs
  bench tangle-paper-800 "$i/tangle-paper.nif" 800x800 200 110 --iso -0.4
  bench tangle-paper-1080 "$i/tangle-paper.nif" 1080x1080 50 50 --iso -0.4
  bench tangle-800 tangle 800x800 50 40
  bench demo-800 "$i/demo.nif" 800x800 20 40
  bench hydrogen-g50-800 "$i/hydrogen-g50.nif" 800x800 10 40
  bench blobs128-g50-800 "$i/blobs128-g50.nif" 800x800 4 60

  python3 - "$WORK" "$OUT/bench.json" <<'EOF'
import json, pathlib, sys
out = {p.stem: json.loads(p.read_text()) for p in sorted(pathlib.Path(sys.argv[1]).glob("*.json"))}
pathlib.Path(sys.argv[2]).write_text(json.dumps(out, indent=1))
print("bench.json:", ", ".join(out) or "nothing")
EOF
  echo "device.sh run: $((SECONDS - started)) s"
}

case "${1:-}" in
  prepare) prepare ;;
  run) run ;;
  *)
    echo "usage: bash bench/device.sh prepare|run" >&2
    exit 2
    ;;
esac
