#!/usr/bin/env bash
# Strong and weak scaling of distributed rendering on this machine (issue #20): 1, 2, 4 and 8 MPI
# ranks of `bonvol render --distributed --threads 1` under mpirun, on a generated hipip-like volume
# exported as raw f32 and mapped by every rank (BONVOL_MAP=always: each rank pages in its part
# only), 512², the default view. Strong: one volume of STRONG³ samples. Weak: BASE³ samples per
# rank (the volume doubles along x, then y, then z). One table row per run, the slowest rank's
# seconds; peak RSS is rank 0's. On a machine with fewer cores than ranks the ranks share them:
# report the numbers as measured.
#   benches/distributed.sh [STRONG=256] [BASE=128]
# Needs the MPI build: cargo build --release --features mpi.
set -euo pipefail
cd "$(dirname "$0")/.."
strong=${1:-256}
base=${2:-128}
bin=target/release/bonvol
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 BONVOL_MAP=always

row() { # ranks, data toml, label
  local json
  json=$(mpirun --oversubscribe -np "$1" "$bin" render default --data "$2" --distributed --threads 1 \
    --size 512x512 --json --out "$dir/out.exr")
  python3 - "$3" "$1" "$json" <<'PY'
import json, sys
label, ranks, d = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
print(f"| {label} | {ranks} | {d['load_seconds']:.3f} | {d['tree_seconds']:.3f} | {d['render_seconds']:.3f} | "
      f"{d['wait_seconds']:.3f} | {d['composite_seconds']:.3f} | {d['seconds']:.3f} | {d['peak_rss_bytes'] / 1e6:.0f} |")
PY
}

echo "| run | ranks | load s | tree + selection s | rays s | wait s | composite s | frame s | rank 0 peak RSS MB |"
echo "|---|---|---|---|---|---|---|---|---|"
"$bin" export --synthetic "hipip-like:$strong" --out "$dir/strong.toml" >/dev/null 2>&1
for r in 1 2 4 8; do row "$r" "$dir/strong.toml" "strong ${strong}³"; done
rm -f "$dir"/strong*
dims=("$base" "$base" "$base")
for r in 1 2 4 8; do
  "$bin" export --synthetic "hipip-like:${dims[0]}x${dims[1]}x${dims[2]}" --out "$dir/weak.toml" >/dev/null 2>&1
  row "$r" "$dir/weak.toml" "weak ${dims[0]}×${dims[1]}×${dims[2]}"
  rm -f "$dir"/weak*
  axis=$(( $(printf '%s\n' "$r" | awk '{print int(log($1)/log(2))}') % 3 ))
  dims[$axis]=$(( dims[axis] * 2 ))
done
