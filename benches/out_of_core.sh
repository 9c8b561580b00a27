#!/usr/bin/env bash
# Out of core, in one command: a generated N³ byte volume exported as raw (so bonvol maps it),
# rendered once in memory and once inside a memory cgroup smaller than the volume itself, with
# each run's time, peak RSS and scratch bytes, and the two images compared (they must be equal).
#
#   benches/out_of_core.sh [N] [LIMIT]     (default 1024 and 768M; needs root for the cgroup)
#
# The in-memory run needs about 9 GB at N = 1024 and the constrained one about as much free disk
# in the temporary folder (its scratch files); both take minutes. Prints a Markdown table.
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-1024}
limit=${2:-768M}
cargo build --release --quiet
bin=$PWD/target/release/bonvol
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" export --synthetic "hipip-like:$n:u8" --out "$work/v.toml"
args=(render --data "$work/v.toml" --size 512x512 --azimuth 30 --elevation 25 --json)

# A memory cgroup (v2, else v1) holding the shell that runs the constrained render.
limit_bytes=$(numfmt --from=iec "$limit")
if [ -f /sys/fs/cgroup/cgroup.controllers ]; then
  cg=/sys/fs/cgroup/bonvol-ooc.$$
  mkdir "$cg"
  echo "$limit_bytes" >"$cg/memory.max"
  echo 0 >"$cg/memory.swap.max" 2>/dev/null || true
else
  cg=/sys/fs/cgroup/memory/bonvol-ooc.$$
  mkdir "$cg"
  echo "$limit_bytes" >"$cg/memory.limit_in_bytes"
fi
trap 'rmdir "$cg" 2>/dev/null; rm -rf "$work"' EXIT

run() { # label, then the command prefix
  local label=$1
  shift
  local start end
  start=$(date +%s.%N)
  "$@" "$bin" "${args[@]}" --out "$work/$label.exr" >"$work/$label.json"
  end=$(date +%s.%N)
  python3 - "$label" "$work/$label.json" "$start" "$end" <<'PY'
import json, sys
label, path, start, end = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
j = json.load(open(path))
print("| %s | %.1f | %.1f | %.2f | %.2f | %.2f | %s |" % (label, end - start, j["tree_seconds"], j["seconds"],
      j["peak_rss_bytes"] / 1e9, j["scratch_peak_bytes"] / 1e9, j["samples_mapped"]))
PY
}
echo "## hipip-like $n³ u8, 512², oblique view"
echo "| run | all s | tree + selection s | frame s | peak RSS GB | scratch GB | mapped |"
echo "|---|---|---|---|---|---|---|"
run in-memory env
# The volume's pages cached by the runs above are charged to their cgroup, not this one: dropped,
# so the constrained run reads its samples under its own limit.
sync
echo 1 >/proc/sys/vm/drop_caches
run "cgroup-$limit" sh -c 'echo $$ >"$0/cgroup.procs"; exec "$@"' "$cg"
"$bin" compare "$work/in-memory.exr" "$work/cgroup-$limit.exr"
