#!/usr/bin/env bash
# The GPU benchmark, in one command: steady-state frames per second of every GPU method (and the
# CPU ray caster beside them) at 1024² on the neghip and CT-head presets, with each method's first
# frame and setup apart and its RMS against the exact image. Each steady-state frame turns the
# camera by half a degree (`bonvol sweep`'s repeats), so it is a camera-only frame: what a method
# keeps between frames it keeps, everything else it redoes.
#
#   benches/gpu.sh [REPEATS]          (default 20; BONVOL_DEVICE picks the device)
#
# Prints a Markdown table per dataset; the full sweep reports are left in a temporary folder.
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-20}
cargo build --release --quiet
bin=target/release/bonvol
out=$(mktemp -d)
"$bin" devices
for scene in neghip cthead; do
  "$bin" sweep "$scene" --methods cpu,gpu,projection,projection-preint,slicing --size 1024x1024 \
    --repeats "$repeats" --max-errors 0 --out "$out/$scene" >/dev/null
  echo
  echo "## $scene, 1024², median of $repeats camera-only frames"
  echo "| method | steady ms | fps | first frame ms | setup ms | rms vs exact |"
  echo "|---|---|---|---|---|---|"
  python3 - "$out/$scene/report.json" <<'PY'
import json, sys
for r in json.load(open(sys.argv[1]))["rows"]:
    s = r["seconds"]
    print("| %s | %.2f | %.1f | %.1f | %.1f | %.5f |" % (
        r["method"], 1e3 * s, 1 / s if s > 0 else float("inf"),
        1e3 * r["first_seconds"], 1e3 * r["setup_seconds"], r["rms"]))
PY
done
echo
echo "reports: $out"
