#!/usr/bin/env python3
"""Compare two run directories bit for bit, less their timings.

  tools/compare_runs.py DIR_A DIR_B

run.h5: every dataset and attribute must be identical (same shape, same bytes).
series.csv: every column but wall_seconds and mlups must be identical as text.
summary.json: every field but the timing fields (and coupled_requests, which follows the
direct path's wall-clock batches) must be identical.
Exit 0 when identical, 1 with the differences listed otherwise.
"""
import json
import sys

import h5py
import numpy as np

SERIES_TIMING = {"wall_seconds", "mlups"}
SUMMARY_TIMING = {"wall_seconds", "mlups", "fluid_seconds", "dem_seconds", "output_seconds",
                  "coupling_seconds", "dem_overlapped_seconds", "coordinator_cpu_seconds",
                  "messaging_cpu_seconds", "link_codec_seconds", "fluid_wait_overhead_seconds",
                  "dem_wait_overhead_seconds",
                  # on the direct path the fluid server answers after a wall-clock batch time
                  "coupled_requests"}


def h5_items(path):
    out = {}
    with h5py.File(path, "r") as f:
        for k, v in f.attrs.items():
            out["/@" + k] = np.asarray(v)
        def visit(name, obj):
            for k, v in obj.attrs.items():
                out["/" + name + "@" + k] = np.asarray(v)
            if isinstance(obj, h5py.Dataset):
                out["/" + name] = obj[()]
        f.visititems(visit)
    return out


def compare_h5(a, b, diffs):
    ia, ib = h5_items(a), h5_items(b)
    for k in sorted(set(ia) | set(ib)):
        if k not in ia or k not in ib:
            diffs.append(f"run.h5 {k}: only in {'A' if k in ia else 'B'}")
            continue
        x, y = np.asarray(ia[k]), np.asarray(ib[k])
        if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
            diffs.append(f"run.h5 {k}: differs")


def compare_series(a, b, diffs):
    def rows(p):
        with open(p) as f:
            lines = f.read().splitlines()
        head = lines[0].split(",")
        keep = [i for i, h in enumerate(head) if h not in SERIES_TIMING]
        return [",".join(l.split(",")[i] for i in keep) for l in lines]
    ra, rb = rows(a), rows(b)
    if ra != rb:
        for n, (x, y) in enumerate(zip(ra, rb)):
            if x != y:
                diffs.append(f"series.csv line {n + 1}: {x} != {y}")
                break
        if len(ra) != len(rb):
            diffs.append(f"series.csv: {len(ra)} != {len(rb)} lines")


def compare_summary(a, b, diffs):
    with open(a) as f:
        sa = json.load(f)
    with open(b) as f:
        sb = json.load(f)
    for k in sorted(set(sa) | set(sb)):
        if k in SUMMARY_TIMING:
            continue
        if sa.get(k) != sb.get(k):
            diffs.append(f"summary.json {k}: {sa.get(k)!r} != {sb.get(k)!r}")


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    a, b = sys.argv[1], sys.argv[2]
    diffs = []
    compare_h5(f"{a}/run.h5", f"{b}/run.h5", diffs)
    compare_series(f"{a}/series.csv", f"{b}/series.csv", diffs)
    compare_summary(f"{a}/summary.json", f"{b}/summary.json", diffs)
    for d in diffs:
        print(d)
    print(f"{a} vs {b}: {'identical (less timings)' if not diffs else str(len(diffs)) + ' differences'}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
