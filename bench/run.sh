#!/usr/bin/env bash
# Builds the benchmarks (Release) and runs them, printing their tables:
#   bench_fluid        fluid kernel MLUPS and fraction of the measured bandwidth roofline
#   bench_dem          DEM particle sub-steps per second per core, by model, N and solid fraction
#   bench_coupling     coupled runs: duct case 9 against the particle-free duct over inproc, ipc
#                      and tcp (the direct fluid-DEM path) and over ipc through the hub, thread
#                      scaling, skipped-work rows, cost of the instability checks
# The fluid and coupling rows are also written to bench/results.json (one object per row: name,
# precision, threads, mlups, roofline_fraction, bytes_per_cell, overhead_fraction; the coupled
# rows also coupling_cpu_fraction: the coordinator's and the ZeroMQ I/O threads' CPU time, and
# the fluid server's codec time for the DEM's messages, over cores x wall time).
#   bench_imb_study    (with --study) run time against error of the IMB coupling; writes
#                      bench/imb_study.csv and, with python3-matplotlib, bench/imb_study.png
#   bench_stability_map (with --stability) the stability stress map (about 10 minutes on one core,
#                      1 with --quick): writes data/stability_map.csv (full sweep only; the map
#                      the coordinator compiles in) and bench/stability_map.png
#   --long-run         100 000 coupled steps of bench/long_run.pbtxt (about a minute), printing
#                      each process's resident memory at the first report and at the end
# Usage: bench/run.sh [--quick] [--study] [--stability] [--long-run]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$here/build-release}"
BUILD_DIR="$build" "$here/scripts/setup.sh" -DCMAKE_BUILD_TYPE=Release
quick=() study=no stability=no long_run=no
for a in "$@"; do
  case "$a" in
    --quick) quick=(--quick) ;;
    --study) study=yes ;;
    --stability) stability=yes ;;
    --long-run) long_run=yes ;;
    *) echo "usage: $0 [--quick] [--study] [--stability] [--long-run]" >&2; exit 2 ;;
  esac
done
# Threads pinned for the kernel benchmark only: a pinned coordinator would pass its one-core
# mask to in-process servers (launch.cpp resets it for child processes).
bind="${OMP_PROC_BIND:-close}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
OMP_PROC_BIND="$bind" "$build/bench/bench_fluid" "${quick[@]}" --json "$tmp/fluid.json"
echo
"$build/bench/bench_dem" "${quick[@]}"
echo
"$build/bench/bench_coupling" "${quick[@]}" --json "$tmp/coupling.json"
/usr/bin/python3 - "$tmp/fluid.json" "$tmp/coupling.json" "$here/bench/results.json" <<'PY'
import json, sys
rows = []
for path in sys.argv[1:3]:
    with open(path) as f:
        rows += json.load(f)
with open(sys.argv[3], "w") as f:
    json.dump(rows, f, indent=1)
print(f"\nbench/results.json: {len(rows)} rows")
PY
if [ "$study" = yes ]; then
  echo
  "$build/bench/bench_imb_study" --csv "$here/bench/imb_study.csv"
  /usr/bin/python3 "$here/tools/plot_study.py" || echo "plot skipped (python3-matplotlib missing?)"
fi
if [ "$stability" = yes ]; then
  echo
  if [ ${#quick[@]} -gt 0 ]; then
    "$build/bench/bench_stability_map" --quick
  else
    "$build/bench/bench_stability_map" --csv "$here/data/stability_map.csv"
    /usr/bin/python3 "$here/tools/plot_stability_map.py" || echo "plot skipped (python3-matplotlib missing?)"
  fi
fi
if [ "$long_run" = yes ]; then
  echo
  out="$(mktemp -d)"
  "$build/coordinator" run "$here/bench/long_run.pbtxt" --out "$out" --quiet 2>&1 | grep -E "memory at step|done," || true
  rm -rf "$out"
fi
