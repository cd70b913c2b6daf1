#!/usr/bin/env bash
# The one-shot hardware check: what a machine with a GPU card runs, in minutes, with no build.
#
#   scripts/gpu-check.sh pack [DIR]        on the build machine: builds `swp` and the GPU test
#                                          binaries (the one dev profile, which is optimised),
#                                          strips them and puts them in DIR (target/gpu-check)
#   scripts/gpu-check.sh run [DIR] [OUT]   on the GPU machine, from the repository's root (the
#                                          validation suite reads docs/terrain/): runs the check
#                                          with DIR's binaries, writing everything to OUT
#                                          (gpu-check-out)
#
# `run` does, in this order (it stops early only at step 1, and exits 1 if a suite failed):
#   1. the adapter report (adapters.json); stops unless a hardware adapter swp can use is there;
#   2. `swp bench step --backend gpu --json` at 1,048,576 particles twice (the first warms the
#      driver's shader cache), then at 16,384, 65,536, 262,144 and 4,000,000, and once more at
#      1,048,576 with --pass-times for each pass's GPU time (bench.jsonl, one object per line; a
#      size the GPU refuses is logged in bench.log and the rest go on);
#   3. the GPU twin suite (tests/gpu.rs), then the validation and stability suites' GPU tests
#      (`NAME::gpu`), all with SWP_REQUIRE_HARDWARE_GPU=1, so a card whose driver is not
#      visible fails rather than passing on a software adapter (twin.log, validation.log,
#      stability.log).
# summary.txt says what passed, with each step's wall time. Seven files in all. Each step has a
# time limit (10 s for nvidia-smi, 30 and 15 s for the adapter reports, 18 s per benchmark size,
# 80, 130 and 70 s for the suites): 461 s in all, so the whole check ends within eight minutes.
#
# Where the machine has no Vulkan loader, set SWP_GPU_LOADERS to a folder of .deb packages
# (libvulkan1 and what it needs) and they are unpacked first; NVIDIA's ICD is looked for where
# the container toolkit puts it when the loader finds none.
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
verb="${1:-}"
dir="${2:-$here/target/gpu-check}"
mkdir -p "$dir"
dir="$(cd "$dir" && pwd)"

# The executables cargo reports building (name, path), one a line, from its JSON messages.
executables() {
  python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable"):
        print(m["target"]["name"], m["executable"])
'
}

pack() {
  cd "$here"
  local built
  built="$({
    cargo build --bin swp --message-format=json
    cargo test --no-run --test gpu --test validation --test stability --message-format=json
  } | executables)"
  for name in swp gpu validation stability; do
    local exe
    exe="$(echo "$built" | awk -v n="$name" '$1 == n { print $2 }' | tail -1)"
    [ -n "$exe" ] || { echo "cargo built no $name binary" >&2; exit 1; }
    strip -o "$dir/$name" "$exe"
  done
  ls -l "$dir"
  du -ch "$dir"/* | tail -1
}

run() {
  local out="${3:-gpu-check-out}"
  mkdir -p "$out"
  out="$(cd "$out" && pwd)"
  cd "$here"
  local summary="$out/summary.txt"
  : > "$summary"
  say() { echo "$*" | tee -a "$summary" >&2; }
  timed() { # NAME SECONDS COMMAND...: runs it for at most SECONDS, logs its wall time
    local name="$1" limit="$2" t0 rc
    shift 2
    t0=$(date +%s)
    set +e
    timeout "$limit" "$@"
    rc=$?
    set -e
    say "$name: $([ $rc -eq 0 ] && echo passed || echo "FAILED (exit $rc)") in $(($(date +%s) - t0)) s"
    return $rc
  }
  if [ -n "${SWP_GPU_LOADERS:-}" ] && ! ldconfig -p | grep libvulkan >/dev/null; then
    for f in "$SWP_GPU_LOADERS"/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
  local icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
  if [ -z "${VK_DRIVER_FILES:-}" ] && [ -e "$icd" ]; then
    export VK_DRIVER_FILES="$icd"
  fi
  export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
  export SWP_REQUIRE_GPU=1 SWP_REQUIRE_HARDWARE_GPU=1
  say "gpu-check on $(hostname) at $(date -u +%FT%TZ)"
  if command -v nvidia-smi >/dev/null; then
    timeout 10 nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee -a "$summary" || true
  fi

  timed adapters 30 "$dir/swp" adapters --require-hardware --json > "$out/adapters.json" || {
    timeout 15 "$dir/swp" adapters | tee -a "$summary" || true
    return 1
  }
  timeout 15 "$dir/swp" adapters | tee -a "$summary" || true

  : > "$out/bench.jsonl"
  # $5: extra flags, split by the shell on purpose (empty: none).
  local bench='"$0" bench step --backend gpu --particles "$1" --steps "$2" --json $5 >> "$3" 2>> "$4"'
  local n steps flags
  while read -r n steps flags; do
    timed "bench step $n particles${flags:+ $flags}" 18 \
      sh -c "$bench" "$dir/swp" "$n" "$steps" "$out/bench.jsonl" "$out/bench.log" "$flags" < /dev/null || true
  done <<'SIZES'
1048576 200
1048576 200
16384 2000
65536 1000
262144 500
4000000 50
1048576 200 --pass-times
SIZES

  local failed=0
  # Each suite's time limit keeps the whole check under eight minutes.
  timed "twin suite" 80 "$dir/gpu" > "$out/twin.log" 2>&1 || failed=1
  timed "validation suite" 130 "$dir/validation" ::gpu > "$out/validation.log" 2>&1 || failed=1
  timed "stability suite" 70 "$dir/stability" ::gpu > "$out/stability.log" 2>&1 || failed=1
  say "files: $(cd "$out" && ls | tr '\n' ' ')"
  return $failed
}

case "$verb" in
  pack) pack ;;
  run) run "$@" ;;
  *)
    sed -n '2,10p' "$0"
    exit 2
    ;;
esac
