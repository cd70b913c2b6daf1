#!/usr/bin/env bash
# docs/smoothing/*.png: the circular-dam-break and pond-boat presets with a fixed and with an
# adaptive smoothing length, each run by `swp simulate` (CPU backend) to the preset's own time
# and drawn at its output cell by `swp-viewer --from` (the water only: objects are not drawn).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p swp -p swp-viewer --bin swp --bin swp-viewer
mkdir -p docs/smoothing
tmp=$(mktemp -d)
trap 'rm -r "$tmp"' EXIT
draw() { # preset, seconds, pixels per cell, full depth
  for smoothing in fixed adaptive; do
    local run="$tmp/$1-$smoothing"
    sed "s/^\[solver\]$/[solver]\nsmoothing = \"$smoothing\"/" "src/scene/presets/$1.toml" > "$run.toml"
    grep -q "smoothing = \"$smoothing\"" "$run.toml"
    target/release/swp simulate "$run.toml" --until "$2" --backend cpu --out "$run"
    target/release/swp-viewer --from "$run" --out "$run-png" --scale "$3" --full-depth "$4"
    mv "$run-png/frame-000000.png" "docs/smoothing/$1-$smoothing.png"
  done
}
draw circular-dam-break 0.3 2 1.0
draw pond-boat 2.0 5 0.5
