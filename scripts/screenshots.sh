#!/usr/bin/env bash
# The README's screenshots: swpd runs a preset in real time with the shared-memory path on (as
# it does for its demo scene), and swp-viewer draws one frame of it after a while.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p swp -p swp-viewer --bin swpd --bin swp-viewer
mkdir -p docs
shot() { # preset, seconds to wait, pixels per cell, full depth, port
  target/release/swpd --listen "127.0.0.1:$5" --backend cpu --demo "$1" >/dev/null &
  local pid=$! tmp
  tmp=$(mktemp -d)
  sleep "$2"
  target/release/swp-viewer --service swp/scene-1/height --frames 1 --scale "$3" --full-depth "$4" --out "$tmp"
  kill -TERM "$pid"
  wait "$pid"
  mv "$tmp"/frame-*.png "docs/$1.png"
  rm -r "$tmp"
}
shot pond-boat 2.5 5 0.5 50091
shot circular-dam-break 0.4 2 1.0 50092
