#!/usr/bin/env python3
"""Draws the clean-flow field of a curved-channel run as the paper's Fig. 10 (Wang et al. 2023):
the velocity magnitude in the mid-plane y = W/2 of the last field frame, solid cells blank,
with the low-velocity region (below a fraction of the peak, default 10 %) outlined in red.
  /usr/bin/python3 tools/plot_channel_flow.py RUN_DIR OUT.png [--title T] [--low 0.1]
Prints the mean and peak speed over the fluid cells and the area fraction of the low region."""
import argparse

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("out")
    ap.add_argument("--title", default="")
    ap.add_argument("--low", type=float, default=0.1, help="low-velocity threshold, fraction of the peak")
    a = ap.parse_args()
    with h5py.File(f"{a.run}/run.h5", "r") as f:
        steps = sorted(f["fields"].keys())
        g = f["fields"][steps[-1]]
        u = np.asarray(g["velocity"])  # [z][y][x][3], m/s
        dx = float(f.attrs["dx"]) if "dx" in f.attrs else None
    nz, ny, nx, _ = u.shape
    speed = np.linalg.norm(u[:, ny // 2, :, :], axis=-1)  # [z][x]
    fluid = np.linalg.norm(u, axis=-1).max(axis=1) > 0  # a cell with flow in some y row: not solid
    peak = speed[fluid].max()
    low = fluid & (speed < a.low * peak)
    print(f"{a.run}: step {int(steps[-1])}, mean speed {speed[fluid].mean():.4g} m/s over the fluid cells of the "
          f"mid-plane, peak {peak:.4g} m/s, low region (< {a.low:g} peak) {low.sum() / fluid.sum():.3%} of the fluid")
    shown = np.where(fluid, speed, np.nan)
    ext = [0, nx, 0, nz] if dx is None else [0, nx * dx * 1e6, 0, nz * dx * 1e6]
    fig, ax = plt.subplots(figsize=(7, 7 * nz / nx + 0.8))
    im = ax.imshow(shown, origin="lower", extent=ext, cmap="viridis")
    ax.contour(np.linspace(ext[0], ext[1], nx), np.linspace(ext[2], ext[3], nz), low.astype(float), levels=[0.5],
               colors="red", linewidths=1.0)
    ax.set_xlabel("x [um]" if dx else "x [cells]")
    ax.set_ylabel("z [um]" if dx else "z [cells]")
    ax.set_title(a.title or a.run)
    fig.colorbar(im, ax=ax, label="|u| [m/s]", shrink=0.8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)


if __name__ == "__main__":
    main()
