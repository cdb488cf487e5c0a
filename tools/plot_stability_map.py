#!/usr/bin/python3
"""Draws bench/stability_map.png from data/stability_map.csv (bench/bench_stability_map --csv).

One panel per case: duct flow (tau vs peak lattice velocity), settling sphere (density ratio vs
Re_p, one marker offset per tau), adhesive suspension (surface energy vs solid fraction).
Marker and colour: stable (green circle; error as annotation), not steady when the run was capped
(light green circle), unstable and caught by the detector (orange triangle), missed by the
detector (red cross), refused by the scene check (grey square).

Usage: /usr/bin/python3 tools/plot_stability_map.py [CSV] [PNG]   (Debian's python3-matplotlib)
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
CSV = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "data", "stability_map.csv")
PNG = sys.argv[2] if len(sys.argv) > 2 else os.path.join(HERE, "..", "bench", "stability_map.png")

STYLE = {
    "stable": dict(marker="o", color="tab:green", label="stable"),
    "not_steady": dict(marker="o", color="yellowgreen", label="stable, capped before steady"),
    "unstable": dict(marker="^", color="tab:orange", label="unstable, caught (exit 4)"),
    "missed": dict(marker="X", color="tab:red", label="unstable, MISSED by the detector"),
    "refused": dict(marker="s", color="tab:gray", label="refused by the scene check (exit 2)"),
}


def num(s):
    try:
        return float(s)
    except ValueError:
        return math.nan


def main():
    with open(CSV, newline="") as f:
        rows = list(csv.DictReader(f))
    fig, axes = plt.subplots(1, 3, figsize=(18, 6))
    seen = set()

    def point(ax, x, y, r, note=None):
        st = STYLE.get(r["status"], STYLE["missed"])
        lab = st["label"] if r["status"] not in seen else None
        seen.add(r["status"])
        ax.scatter([x], [y], marker=st["marker"], c=st["color"], s=90, edgecolors="k", linewidths=0.5, label=lab,
                   zorder=3)
        if note:
            ax.annotate(note, (x, y), textcoords="offset points", xytext=(5, 5), fontsize=7)

    def err_note(r):
        e = num(r["error"])
        return None if math.isnan(e) else "%+.2g%%" % (100 * e)

    # duct: tau - 1/2 on a log axis (tau itself in the tick labels)
    ax = axes[0]
    taus = sorted({num(r["tau"]) for r in rows if r["case"] == "duct"})
    for r in rows:
        if r["case"] == "duct":
            point(ax, num(r["tau"]) - 0.5, num(r["u_lattice"]), r, err_note(r))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([t - 0.5 for t in taus])
    ax.set_xticklabels(["%g" % t for t in taus], rotation=60, fontsize=8)
    ax.minorticks_off()
    ax.set_xlabel("tau (axis: tau - 1/2, log)")
    ax.set_ylabel("exact peak lattice velocity u")
    ax.set_title("duct flow 16x16x16, L2 error of u_x")

    # sphere: density ratio vs Re_p; the tau values side by side
    ax = axes[1]
    sph = [r for r in rows if r["case"] == "sphere"]
    staus = sorted({num(r["tau"]) for r in sph})
    for r in sph:
        k = staus.index(num(r["tau"]))
        shift = 1.0 + 0.12 * (k - (len(staus) - 1) / 2)
        point(ax, num(r["density_ratio"]), num(r["re_p"]) * shift, r, err_note(r))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("particle / fluid density ratio")
    ax.set_ylabel("Re_p (target; tau " + ", ".join("%g" % t for t in staus) + " from low to high)")
    ax.set_title("settling sphere d = 6 cells, peak speed vs Abraham")

    ax = axes[2]
    for r in rows:
        if r["case"] == "suspension":
            point(ax, 100 * num(r["solid_fraction"]), 1e3 * num(r["surface_energy"]), r)
    ax.set_xlabel("solid fraction [%]")
    ax.set_ylabel("surface energy [mJ/m^2]")
    ax.set_yscale("symlog", linthresh=1)
    ax.set_title("adhesive JKR suspension (tau 0.65, u 0.02)")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
    handles, labels = [], []
    for a in axes:
        h, lab = a.get_legend_handles_labels()
        handles += h
        labels += lab
    fig.legend(handles, labels, loc="lower center", ncol=5)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(PNG, dpi=110)
    print("wrote", PNG)


if __name__ == "__main__":
    main()
