#!/usr/bin/python3
"""Figures of the paper's studies (Wang et al. 2023, sections 4.1-4.2) from a study directory.

  /usr/bin/python3 tools/plot_paper.py SUBCOMMAND --study DIR [-o PNG] [options]

One PNG per command (default DIR/<subcommand>.png; map: DIR/map_<group>.png):
  fig7   duct_case1-3 (non-adhesive, Re 6.75 / 50 / 101): cross-section positions (y, z) of the
         last particle frame (--frames K: the last K overlaid) and the histogram of the distance
         from the centreline r/H (H = W/2), the 0.3H-0.7H band shaded.
  fig8   duct_case4-10 in the paper's panel order (a)-(g) = cases 8, 9, 10, 4, 6, 5, 7: a
         cross-section (y-z) and a side view (x-z) of the last frame, particles coloured by
         agglomerate (singles grey, black edge: touching a wall).
  map    the stable aggregation distribution map (Fig. 9, S4, S5 with the points of S6):
         --group gamma (cases 8, 9, 10), re (4, 6, 9) or cp (5, 6, 7); the limit curves of
         tools/paper_duct.py for the G, gamma, viscosity and duct of each case's scene copy, and
         the agglomerates of size >= 2 at the last report of agglomerates.csv as points
         (box_distance, far_distance) and (box_distance, near_distance). Prints how many fall
         outside the stable band. Far and near members bound all members, so a case whose far
         and near points are inside has all members inside.
  fig10  the clean curved-channel flow of each open angle (clean_alpha<angle> or the clean
         companion of the angle's first Table 6 case), each drawn by tools/plot_channel_flow.py
         and tiled into one PNG.
  fig12  v/v0 against time for curved_case1-7, panels R_F = 0.101 (cases 1, 3, 5, 7) and 0.064
         (2, 4, 6) (Table 6, from tools/make_paper_scenes.CASES); v = series.csv mean_ux of the
         case, v0 that of its clean companion at the same steps (tools/study.py's
         v_over_v0(study_dir, case) when it exists).
  s10    curved_case1-7: the particles of the last frame in the x-z plane over the channel's walls,
         coloured by agglomerate (the end states of Fig. S10).
  settling  the duct cases' fraction of particles at 0.3H-0.7H and mean r/H against time, with
         the time from which each stays within its sampling noise of the last quarter's value.
  sizes  agglomerate sizes against time (number of agglomerates of size >= 2, their mean size,
         the largest) and the final size histogram, from agglomerates.csv; --cases (default the
         duct cases with adhesion, gamma > 0 in their scene).

A study directory (tools/study.py) holds study.json ({"cases": [{"name", "scene", "scene_copy",
"out", "clean", "clean_of", "status", ...}]}) and one run directory per case (README "Output").
Cases missing from the study or without the files a figure needs are skipped with a note on
stderr; a subcommand with none of its cases exits 2. --cases NAME... replaces a subcommand's
case list. Needs Debian's python3-numpy, python3-h5py, python3-matplotlib, python3-protobuf.
"""
import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import tempfile

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import paper_duct  # noqa: E402
from make_paper_scenes import CASES as CURVED_CASES  # noqa: E402  Table 6: (case, angle, G, R_F)
from scene_proto import load_scene, parse_scene  # noqa: E402

UM = 1e6  # m -> um
# Table 5: case -> (G [MPa/m], gamma [mJ/m^2], C_p [%], the paper's Re); Re from section 4.1 and
# the Fig. 8 caption. Labels only: what is plotted comes from each case's scene.
TABLE5 = {1: (1, 0, 1, 6.75), 2: (7.4, 0, 1, 50), 3: (15, 0, 1, 101), 4: (1, 3, 1, 6.75),
          5: (5, 3, 0.5, 33.75), 6: (5, 3, 1, 33.75), 7: (5, 3, 1.5, 33.75), 8: (10, 1, 1, 67.5),
          9: (10, 3, 1, 67.5), 10: (10, 30, 1, 67.5)}
FIG8_ORDER = [8, 9, 10, 4, 6, 5, 7]  # Fig. 8 (a)-(g)
MAP_GROUPS = {"gamma": [8, 9, 10], "re": [4, 6, 9], "cp": [5, 6, 7]}  # Fig. 9, S4, S5
MAP_TITLES = {"gamma": "Fig. 9: surface energy", "re": "Fig. S4: Reynolds number", "cp": "Fig. S5: concentration"}
ANGLES = [60, 90, 120, 180]  # Fig. 10 (a)-(d)


class NoCases(Exception):
    """A subcommand found none of its cases (exit 2)."""


def note(msg):
    print(f"plot_paper: {msg}", file=sys.stderr)


def duct_name(k):
    return f"duct_case{k}"


def curved_name(k):
    return f"curved_case{k}"


# --- the study -------------------------------------------------------------------------------

class Study:
    def __init__(self, path):
        self.path = path
        index = os.path.join(path, "study.json")
        if not os.path.isfile(index):
            raise NoCases(f"{index} not found: not a study directory (tools/study.py writes study.json)")
        with open(index) as f:
            data = json.load(f)
        self.cases = {c["name"]: c for c in data.get("cases", []) if "name" in c}
        self._scenes = {}

    def run_dir(self, name):
        out = self.cases[name].get("out") or name
        return out if os.path.isabs(out) else os.path.join(self.path, out)

    def file(self, name, rel):
        return os.path.join(self.run_dir(name), rel)

    def status(self, name):
        return self.cases[name].get("status")

    def clean_of(self, name):
        clean = self.cases.get(name, {}).get("clean")
        if not clean and name + ".clean" in self.cases:
            clean = name + ".clean"
        return clean

    def scene(self, name):
        """The scene as run: scene_copy, else run.h5's scene text, else the original scene."""
        if name in self._scenes:
            return self._scenes[name]
        case = self.cases[name]
        scene = None
        p = case.get("scene_copy")
        if p:
            for cand in ([p] if os.path.isabs(p) else [os.path.join(self.path, p), p, os.path.join(ROOT, p)]):
                if os.path.isfile(cand):
                    scene = load_scene(cand)
                    break
        h5 = self.file(name, "run.h5")
        if scene is None and os.path.isfile(h5):
            with h5py.File(h5, "r") as f:
                text = f.attrs.get("scene")
            if text is not None:
                scene = parse_scene(text.decode() if isinstance(text, bytes) else str(text))
        if scene is None and case.get("scene"):
            p = case["scene"]
            for cand in ([p] if os.path.isabs(p) else [os.path.join(self.path, p), p, os.path.join(ROOT, p)]):
                if os.path.isfile(cand):
                    note(f"{name}: no scene copy, reading the original scene {cand}")
                    scene = load_scene(cand)
                    break
        if scene is None:
            raise LookupError(f"{name}: no scene (no scene_copy, no scene in run.h5)")
        self._scenes[name] = scene
        return scene


def select(study, cmd, names, needs):
    """The names that are in the study and have every file in needs (a tuple: any one of them);
    the others skipped with a note. None: NoCases."""
    found = []
    for name in names:
        if name not in study.cases:
            note(f"{cmd}: skipping {name}: not in {os.path.join(study.path, 'study.json')}")
            continue
        missing = []
        for need in needs:
            alts = need if isinstance(need, tuple) else (need,)
            if not any(os.path.isfile(study.file(name, a)) for a in alts):
                missing.append(" or ".join(alts))
        if missing:
            note(f"{cmd}: skipping {name}: no {', '.join(missing)} in {study.run_dir(name)} "
                 f"(status {study.status(name)})")
            continue
        if study.status(name) not in (None, "done"):
            note(f"{cmd}: {name} has status {study.status(name)}: plotting what it wrote")
        found.append(name)
    if not found:
        raise NoCases(f"{cmd}: none of its cases ({', '.join(names)}) has its output in {study.path}")
    return found


def read_csv(path):
    """Columns of a CSV as float arrays (empty arrays for a header-only file)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        rows = [r for r in reader if r]
    cols = {}
    for j, key in enumerate(header):
        cols[key] = np.array([float(r[j]) if j < len(r) and r[j].strip() else math.nan for r in rows])
    return cols


class DuctSetup:
    """A duct case's parameters, read from its scene (and run.h5 for the centreline)."""

    def __init__(self, study, name):
        sc = study.scene(name)
        self.name = name
        self.origin = np.array([sc.domain.origin.x, sc.domain.origin.y, sc.domain.origin.z])
        self.size = np.array([sc.domain.size.x, sc.domain.size.y, sc.domain.size.z])
        self.width_y, self.width_z = float(self.size[1]), float(self.size[2])
        self.rho = sc.fluid.density
        self.nu = sc.fluid.kinematic_viscosity
        self.mu = self.rho * self.nu
        self.G = sc.fluid.pressure_gradient.x
        p = sc.particles
        self.gamma = p.surface_energy if p.HasField("surface_energy") else 0.0
        radii = [q.radius for q in p.particle]
        fill_fraction = 0.0
        for fl in p.fill:
            kind = fl.WhichOneof("size")
            if kind == "radius":
                radii.append(fl.radius)
            elif kind == "uniform_radius":
                radii.append(0.5 * (fl.uniform_radius.min + fl.uniform_radius.max))
            elif kind == "lognormal_radius":
                radii.append(fl.lognormal_radius.median)
            if fl.WhichOneof("amount") == "volume_fraction":
                fill_fraction += fl.volume_fraction
        self.centre = self.origin + 0.5 * self.size
        self.axis = 0
        h5 = study.file(name, "run.h5")
        if os.path.isfile(h5):
            with h5py.File(h5, "r") as f:
                if "centreline_point" in f.attrs:
                    self.centre = np.asarray(f.attrs["centreline_point"], dtype=float)
                if "centreline_axis" in f.attrs:
                    self.axis = int(f.attrs["centreline_axis"])
                if not radii and "particles" in f:
                    for key in sorted(f["particles"].keys()):
                        if "radius" in f["particles"][key] and f["particles"][key]["radius"].shape[0]:
                            radii = list(np.asarray(f["particles"][key]["radius"]))
                            break
        if not radii:
            note(f"{name}: no particle radius in the scene or run.h5; taking the paper's 2.5 um")
            radii = [2.5e-6]
        self.radius = float(np.median(radii))
        listed = sum(4 / 3 * math.pi * q.radius ** 3 for q in p.particle) / float(np.prod(self.size))
        self.cp = fill_fraction + listed
        self.re = paper_duct.reynolds_number(self.G, self.mu, self.rho, self.width_y, self.width_z) if self.G else 0.0
        m = re.match(r"duct_case(\d+)$", name)
        self.case = int(m.group(1)) if m else None  # Table 5's case (labels only)

    def distance(self, pos):
        """Distance of points [N][3] from the centreline."""
        d = np.asarray(pos, dtype=float) - self.centre
        d[:, self.axis] = 0.0
        return np.linalg.norm(d, axis=1)

    def label(self):
        paper = TABLE5.get(self.case)
        s = f"G {self.G / 1e6:g} MPa/m, Re {self.re:.3g}"
        if paper:
            s += f" (paper {paper[3]:g})"
        if self.gamma:
            s += f", $\\gamma$ {self.gamma * 1e3:g} mJ/m$^2$"
        if self.cp:
            s += f", $C_p$ {self.cp * 100:.3g} %"
        return s


def particle_frames(path, last=1):
    """The last `last` particle frames of run.h5 that hold particles: [(step, time, {name: array})]."""
    frames = []
    with h5py.File(path, "r") as f:
        if "particles" not in f:
            return frames
        keys = sorted(f["particles"].keys(), key=int)
        for key in reversed(keys):
            g = f["particles"][key]
            if "position" not in g or g["position"].shape[0] == 0:
                continue
            data = {k: np.asarray(g[k]) for k in g.keys()}
            frames.append((int(g.attrs.get("step", int(key))), float(g.attrs.get("time", math.nan)), data))
            if len(frames) == last:
                break
    return frames[::-1]


def frame_labels(frame, name):
    """The frame's agglomerate labels (run.h5 `agglomerate`); None, with a note, without them."""
    if "agglomerate" in frame:
        return np.asarray(frame["agglomerate"], dtype=np.int64)
    note(f"{name}: the particle frame has no agglomerate labels (written by an older coordinator)")
    return None


def last_report_agglomerates(study, name):
    """(step, columns) of the last report step of agglomerates.csv, or (None, None)."""
    cols = read_csv(study.file(name, "agglomerates.csv"))
    if cols.get("step") is None or not cols["step"].size:
        return None, None
    last = cols["step"].max()
    keep = cols["step"] == last
    return int(last), {k: v[keep] for k, v in cols.items()}


# --- drawing helpers ---------------------------------------------------------------------------

def discs(ax, x, y, d, facecolors, edgecolors="none", alpha=None, linewidths=0.8):
    """Circles of diameter d in data units centred at (x, y)."""
    if len(x) == 0:
        return
    ax.add_collection(EllipseCollection(d, d, np.zeros(len(x)), units="xy", offsets=np.column_stack([x, y]),
                                        offset_transform=ax.transData, facecolors=facecolors,
                                        edgecolors=edgecolors, alpha=alpha, linewidths=linewidths))


def box_outline(ax, w, h):
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], color="black", lw=1.0)
    ax.set_xlim(-0.03 * w, 1.03 * w)
    ax.set_ylim(-0.03 * h, 1.03 * h)
    ax.set_aspect("equal")


def agglomerate_colours(labels, wall=None):
    sizes = np.bincount(labels) if labels.size else np.zeros(0, dtype=int)
    palette = [plt.get_cmap("tab10")(k) for k in range(10) if k != 7]  # tab10 without its grey
    palette += [plt.get_cmap("Dark2")(k) for k in range(8)]
    face = [(0.75, 0.75, 0.75, 1.0) if sizes[lab] < 2 else palette[lab % len(palette)] for lab in labels]
    edge = "none"
    if wall is not None:
        edge = [(0, 0, 0, 1) if w else (0, 0, 0, 0) for w in wall]
    return face, edge, sizes


def panel_letter(name, figure_names, k):
    """The paper's panel letter of a case (its place in the figure's own case list), so that a
    partial study keeps the paper's letters; else by position."""
    pos = figure_names.index(name) if name in figure_names else k
    return "abcdefghijklmnopqrstuvwxyz"[pos] if pos < 26 else str(pos)


def legend(ax, **kw):
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def save(fig, path):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


# --- subcommands ------------------------------------------------------------------------------

def cmd_fig7(args, study):
    names = select(study, "fig7", args.cases or [duct_name(k) for k in (1, 2, 3)], ["run.h5"])
    fig, axes = plt.subplots(2, len(names), figsize=(4.6 * len(names), 9), squeeze=False,
                             gridspec_kw={"height_ratios": [1.15, 1]})
    bins = np.linspace(0, math.sqrt(2), 30)
    for k, name in enumerate(names):
        s = DuctSetup(study, name)
        frames = particle_frames(study.file(name, "run.h5"), args.frames)
        top, bottom = axes[0][k], axes[1][k]
        h = 0.5 * s.width_y
        if not frames:
            note(f"fig7: {name}: run.h5 holds no particle frame")
            top.set_title(f"{name}: no particles")
            continue
        dist = []
        for j, (step, time, fr) in enumerate(frames):
            yz = (fr["position"][:, 1:3] - s.origin[1:3]) * UM
            last = j == len(frames) - 1
            discs(top, yz[:, 0], yz[:, 1], 2 * fr["radius"] * UM, "tab:blue" if last else "tab:gray",
                  alpha=0.8 if last else 0.25)
            dist.append(s.distance(fr["position"]) / h)
        dist = np.concatenate(dist)
        box_outline(top, s.width_y * UM, s.width_z * UM)
        cy, cz = (s.centre[1:3] - s.origin[1:3]) * UM
        t = np.linspace(0, 2 * math.pi, 200)
        for f in (0.3, 0.7):
            top.plot(cy + f * h * UM * np.cos(t), cz + f * h * UM * np.sin(t), "--", color="tab:orange", lw=0.8)
        top.set_xlabel("y [um]")
        top.set_ylabel("z [um]")
        step = frames[-1][0]
        top.set_title(f"({panel_letter(name, [duct_name(c) for c in (1, 2, 3)], k)}) {name}\n{s.label()}\nstep {step}, "
                      f"{len(frames)} frame(s), {len(frames[-1][2]['position'])} particles", fontsize=9)
        # Reference: centres spread evenly over the square they can reach (|y|, |z| <= H - r).
        g = np.linspace(-(h - s.radius), h - s.radius, 301)
        gy, gz = np.meshgrid(g, g)
        ref = np.histogram(np.hypot(gy, gz).ravel() / h, bins)[0] / gy.size
        got = np.histogram(dist, bins)[0] / max(1, dist.size)
        bottom.axvspan(0.3, 0.7, color="tab:orange", alpha=0.2, label="0.3H-0.7H")
        bottom.stairs(got, bins, fill=True, alpha=0.7, color="tab:blue", label="particles")
        bottom.stairs(ref, bins, color="black", ls="--", label="evenly dispersed")
        bottom.set_xlabel("r / H (distance from the centreline, H = W/2)")
        bottom.set_ylabel("fraction of particles")
        legend(bottom, fontsize=8)
        inband = np.mean((dist >= 0.3) & (dist <= 0.7))
        band_ref = np.mean((np.hypot(gy, gz) / h >= 0.3) & (np.hypot(gy, gz) / h <= 0.7))
        print(f"{name}: {inband:.1%} of the particles at 0.3H-0.7H (evenly dispersed: {band_ref:.1%}), "
              f"{dist.size} positions from {len(frames)} frame(s) up to step {step}")
    fig.suptitle("Fig. 7: lateral distribution of non-adhesive particles")
    fig.tight_layout()
    save(fig, args.output)


def cmd_fig8(args, study):
    names = select(study, "fig8", args.cases or [duct_name(k) for k in FIG8_ORDER], ["run.h5"])
    fig, axes = plt.subplots(len(names), 2, figsize=(13, 3.3 * len(names)), squeeze=False,
                             gridspec_kw={"width_ratios": [1, 3.2]})
    for k, name in enumerate(names):
        s = DuctSetup(study, name)
        frames = particle_frames(study.file(name, "run.h5"))
        a_yz, a_xz = axes[k]
        letter = panel_letter(name, [duct_name(c) for c in FIG8_ORDER], k)
        if not frames:
            note(f"fig8: {name}: run.h5 holds no particle frame")
            a_yz.set_title(f"({letter}) {name}: no particles")
            continue
        step, _, fr = frames[-1]
        labels = frame_labels(fr, name)
        if labels is None:
            continue
        face, edge, sizes = agglomerate_colours(labels, fr.get("wall_contact"))
        order = np.argsort(sizes[labels], kind="stable")  # singles first, agglomerates drawn over them
        face = [face[i] for i in order]
        edge = edge if isinstance(edge, str) else [edge[i] for i in order]
        rel = (fr["position"][order] - s.origin) * UM
        d = 2 * fr["radius"][order] * UM
        discs(a_yz, rel[:, 1], rel[:, 2], d, face, edge)
        box_outline(a_yz, s.width_y * UM, s.width_z * UM)
        a_yz.set_xlabel("y [um]")
        a_yz.set_ylabel("z [um]")
        discs(a_xz, rel[:, 0], rel[:, 2], d, face, edge)
        box_outline(a_xz, s.size[0] * UM, s.width_z * UM)
        a_xz.set_xlabel("x [um] (flow)")
        n_agg = int(np.sum(sizes >= 2))
        largest = int(sizes.max()) if sizes.size else 0
        a_yz.set_title(f"({letter}) {name}", fontsize=9, loc="left")
        a_xz.set_title(f"{s.label()}; step {step}: {len(labels)} particles, {n_agg} agglomerates (size >= 2), "
                       f"largest {largest}, {int(np.sum(sizes == 1))} singles (grey)", fontsize=9)
        print(f"{name}: step {step}, {n_agg} agglomerates of size >= 2, largest {largest}, "
              f"{int(np.sum(sizes == 1))} singles")
    fig.suptitle("Fig. 8: adhesive particles by agglomerate (singles grey; black edge: touching a wall)")
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    save(fig, args.output)


def map_counts(setup, cols):
    """Classifies the far and near member points of the agglomerates of size >= 2:
    {'agglomerates', 'points', 'above', 'below', 'beyond', 'outside'} and the point arrays."""
    big = cols["size"] >= 2
    c = cols["box_distance"][big]
    far, near = cols["far_distance"][big], cols["near_distance"][big]
    out = {"agglomerates": int(big.sum()), "points": int(2 * big.sum()), "c": c, "far": far, "near": near}
    cc, ss = np.concatenate([c, c]), np.concatenate([far, near])
    above, below, beyond = paper_duct.classify_members(cc, ss, setup.G, setup.mu, setup.gamma, setup.width_y,
                                                       setup.width_z, setup.radius)
    out.update(above=int(above.sum()), below=int(below.sum()), beyond=int(beyond.sum()),
               outside=int(above.sum() + below.sum()), mask=above | below)
    return out


def cmd_map(args, study):
    group = args.group
    names = select(study, "map", args.cases or [duct_name(k) for k in MAP_GROUPS[group]],
                   ["agglomerates.csv"])
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 5.4), squeeze=False)
    for k, (ax, name) in enumerate(zip(axes[0], names)):
        s = DuctSetup(study, name)
        letter = panel_letter(name, [duct_name(c) for c in MAP_GROUPS[group]], k)
        title = f"({letter}) {name}\n{s.label()}"
        cap = paper_duct.member_distance_cap(s.width_y, s.width_z, s.radius) * UM
        if s.gamma > 0 and s.G > 0:
            c, lo, up = paper_duct.limit_curves(s.G, s.mu, s.gamma, s.width_y, s.width_z, s.radius)
            ax.fill_between(c * UM, lo * UM, up * UM, color="tab:green", alpha=0.15, label="stable ($R_F \\leq 1$)")
            ax.plot(c * UM, up * UM, color="tab:green", lw=1.5, label="upper limit")
            ax.plot(c * UM, lo * UM, color="tab:green", lw=1.5, ls="--", label="lower limit")
            if args.diagonal:
                cd, lod, upd = paper_duct.limit_curves(s.G, s.mu, s.gamma, s.width_y, s.width_z, s.radius,
                                                       angle=math.pi / 4)
                ax.plot(cd * UM, upd * UM, color="tab:gray", lw=0.8, label="limits, diagonal profile")
                ax.plot(cd * UM, lod * UM, color="tab:gray", lw=0.8)
        else:
            note(f"map: {name}: gamma {s.gamma:g}, G {s.G:g}: no stable band to draw")
        step, cols = last_report_agglomerates(study, name)
        if cols is None:
            note(f"map: {name}: no agglomerate rows")
        else:
            m = map_counts(s, cols)
            ax.plot(m["c"] * UM, m["far"] * UM, "^", color="tab:red", ms=6, label="$P_f$ (farthest member)")
            ax.plot(m["c"] * UM, m["near"] * UM, "v", color="tab:blue", ms=6, label="$P_n$ (nearest member)")
            cc = np.concatenate([m["c"], m["c"]])[m["mask"]]
            ss = np.concatenate([m["far"], m["near"]])[m["mask"]]
            ax.plot(cc * UM, ss * UM, "o", mfc="none", mec="black", ms=11, label="outside the band")
            line = (f"{name}: step {step}: {m['agglomerates']} agglomerates of size >= 2, {m['points']} member points "
                    f"(far and near): outside the stable band: {m['outside']} (above the upper limit "
                    f"{m['above']}, below the lower {m['below']}); centre beyond the map (> W/2 - r) {m['beyond']}")
            if s.gamma <= 0:
                line += " [no adhesion: every separated pair is outside]"
            print(line)
            title += f"\nstep {step}: {m['agglomerates']} agglomerates, {m['outside']}/{m['points']} points outside"
        ax.plot([0, cap], [0, cap], color="black", lw=0.5, ls=":")
        reach = math.hypot(s.width_y, s.width_z) / 2 * UM if args.diagonal else cap
        ax.set_xlim(0, 1.05 * reach)
        ax.set_ylim(0, 1.05 * reach)
        ax.set_xlabel("distance of the agglomerate centre from the centreline [um]")
        ax.set_ylabel("distance of the member centre from the centreline [um]")
        ax.set_title(title, fontsize=9)
        legend(ax, fontsize=7, loc="best")
    fig.suptitle(f"Stable aggregation distribution map ({MAP_TITLES[group]}); mid-plane duct profile")
    fig.tight_layout()
    save(fig, args.output)


def fig10_runs(study):
    """(title, case name) of each open angle's clean run."""
    runs = []
    for angle in ANGLES:
        names = [n for n in study.cases if re.search(rf"clean_alpha{angle}$", n)]
        names += [curved_name(c) + ".clean" for c, a, _, _ in CURVED_CASES if a == angle]
        names += [study.clean_of(curved_name(c)) for c, a, _, _ in CURVED_CASES if a == angle]
        chosen = next((n for n in names if n and n in study.cases and os.path.isfile(study.file(n, "run.h5"))), None)
        if chosen is None:
            note(f"fig10: skipping the {angle} deg channel: no clean run (clean_alpha{angle} or "
                 f"curved_case<k>.clean) with run.h5 in the study")
            continue
        runs.append((f"({'abcd'[ANGLES.index(angle)]}) alpha = {angle} deg ({chosen})", chosen))
    return runs


def cmd_fig10(args, study):
    if args.cases:
        names = select(study, "fig10", args.cases, ["run.h5"])
        runs = [(f"({panel_letter(n, [], k)}) {n}", n) for k, n in enumerate(names)]
    else:
        runs = fig10_runs(study)
        if not runs:
            raise NoCases(f"fig10: no clean curved-channel run (clean_alpha* or curved_case*.clean) in {study.path}")
    images = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = []  # plot_channel_flow.py runs side by side (each one mostly imports matplotlib)
        for k, (title, name) in enumerate(runs):
            png = os.path.join(tmp, f"{k}.png")
            cmd = [sys.executable, os.path.join(HERE, "plot_channel_flow.py"), study.run_dir(name), png,
                   "--title", title, "--low", str(args.low)]
            jobs.append((name, png, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
        for name, png, proc in jobs:
            out, err = proc.communicate()
            sys.stdout.write(out)
            if proc.returncode != 0 or not os.path.isfile(png):
                note(f"fig10: plot_channel_flow.py failed on {name} (exit {proc.returncode}): {err.strip()[-400:]}")
                continue
            images.append(plt.imread(png))
    if not images:
        raise NoCases("fig10: plot_channel_flow.py drew none of the clean runs")
    cols = 2 if len(images) > 1 else 1
    rows = math.ceil(len(images) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 7 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img in zip(axes.ravel(), images):
        ax.imshow(img)
    fig.suptitle(f"Fig. 10: clean flow, |u| in the mid-plane (red: below {args.low:g} of the peak)")
    fig.tight_layout()
    save(fig, args.output)


def _ratio_from_study_tool(result):
    """(time, v/v0) from what tools/study.py's v_over_v0 returns, if its shape is recognised."""
    try:
        if isinstance(result, dict):
            t = result.get("time")
            v = next((result[k] for k in ("v_over_v0", "ratio", "v/v0") if k in result), None)
            return (np.asarray(t, float), np.asarray(v, float)) if t is not None and v is not None else None
        if isinstance(result, (tuple, list)) and len(result) in (2, 3) and not isinstance(result[0], dict):
            t, v = result[-2], result[-1]
            t, v = np.asarray(t, float), np.asarray(v, float)
            return (t, v) if t.shape == v.shape and t.ndim == 1 else None
        if isinstance(result, (tuple, list)) and result and isinstance(result[0], dict):
            return _ratio_from_study_tool({k: [r[k] for r in result] for k in result[0]})
    except (TypeError, ValueError, KeyError):
        return None
    return None


def v_over_v0(study, name, mode):
    """(time, v/v0, note) for a curved case: tools/study.py's v_over_v0 when it exists (and mode is
    'same'), else mean_ux of the case's series.csv over its clean companion's at the same steps
    ('same') or over the companion's last value ('last')."""
    if mode == "same" and os.path.isfile(os.path.join(HERE, "study.py")):
        try:
            import study as study_tool
            if hasattr(study_tool, "v_over_v0"):
                got = _ratio_from_study_tool(study_tool.v_over_v0(study.path, name))
                if got is not None:
                    return got[0], got[1], "tools/study.py"
                note(f"fig12: {name}: study.v_over_v0's answer not understood; computing v/v0 here")
        except Exception as e:  # a tool written in parallel: fall back to the series
            note(f"fig12: {name}: study.v_over_v0 failed ({type(e).__name__}: {e}); computing v/v0 here")
    clean = study.clean_of(name)
    if not clean or clean not in study.cases or not os.path.isfile(study.file(clean, "series.csv")):
        note(f"fig12: skipping {name}: no clean companion with series.csv (clean: {clean})")
        return None
    case_s, clean_s = read_csv(study.file(name, "series.csv")), read_csv(study.file(clean, "series.csv"))
    if mode == "last":
        ok = np.isfinite(clean_s["mean_ux"])
        v0 = clean_s["mean_ux"][ok][-1] if ok.any() else math.nan
        return case_s["time"], case_s["mean_ux"] / v0, f"v0 = {clean}'s last mean_ux"
    v0_at = dict(zip(clean_s["step"].astype(np.int64), clean_s["mean_ux"]))
    steps = case_s["step"].astype(np.int64)
    keep = np.array([st in v0_at and v0_at[st] != 0 for st in steps], dtype=bool)
    if not keep.all():
        dropped = steps[~keep]
        note(f"fig12: {name}: {dropped.size} report step(s) without a nonzero clean value in {clean} "
             f"(first {dropped[0]}); not drawn (--v0 last uses the clean run's last value)")
    v0 = np.array([v0_at[st] for st in steps[keep]])
    return case_s["time"][keep], case_s["mean_ux"][keep] / v0, f"v0 = {clean} at the same steps"


def cmd_fig12(args, study):
    names = select(study, "fig12", args.cases or [curved_name(c) for c, _, _, _ in CURVED_CASES], ["series.csv"])
    table = {curved_name(c): (c, a, g, rf) for c, a, g, rf in CURVED_CASES}
    panels = sorted({rf for _, _, _, rf in CURVED_CASES}, reverse=True)
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 5), squeeze=False)
    drawn = 0
    for k, rf in enumerate(panels):
        ax = axes[0][k]
        for name in names:
            c, a, g, rf_case = table.get(name, (None, None, None, None))
            if rf_case != rf and not (rf_case is None and k == 0):
                continue
            got = v_over_v0(study, name, args.v0)
            if got is None:
                continue
            t, ratio, how = got
            label = f"case {c}: $\\alpha$ = {a} deg, G = {g} MPa/m" if c else name
            ax.plot(t * 1e3, ratio, label=label)
            drawn += 1
            fin = ratio[np.isfinite(ratio)]
            print(f"{name}: v/v0 from {how}: {fin.size} points, last {fin[-1]:.4f}, lowest {fin.min():.4f}"
                  if fin.size else f"{name}: no finite v/v0")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("$v / v_0$")
        ax.set_title(f"({'ab'[k] if k < 2 else k}) $R_F$ = {rf}")
        ax.axhline(1.0, color="black", lw=0.5)
        legend(ax, fontsize=8)
    if not drawn:
        raise NoCases("fig12: no case with both its series.csv and a clean companion's")
    fig.suptitle("Fig. 12: mean velocity in the curved channels over the clean flow's")
    fig.tight_layout()
    save(fig, args.output)


def size_history(cols):
    """Per report step: time, number of agglomerates of size >= 2, their mean size, the largest."""
    steps = np.unique(cols["step"])
    out = {k: [] for k in ("time", "count", "mean", "largest")}
    for st in steps:
        sel = cols["step"] == st
        sz = cols["size"][sel]
        big = sz[sz >= 2]
        out["time"].append(cols["time"][sel][0])
        out["count"].append(big.size)
        out["mean"].append(big.mean() if big.size else math.nan)
        out["largest"].append(sz.max() if sz.size else 0)
    return steps, {k: np.asarray(v, float) for k, v in out.items()}


def cmd_sizes(args, study):
    if args.cases:
        names = args.cases
    else:
        names = []
        for k in range(1, 11):
            name = duct_name(k)
            if name not in study.cases:
                continue
            try:
                if DuctSetup(study, name).gamma > 0:
                    names.append(name)
            except LookupError as e:
                note(f"sizes: {e}")
        if not names:
            raise NoCases(f"sizes: no duct case with adhesion (gamma > 0) in {study.path}")
    names = select(study, "sizes", names, ["agglomerates.csv"])
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    (a_n, a_mean), (a_max, a_hist) = axes
    largest_final = []
    for name in names:
        cols = read_csv(study.file(name, "agglomerates.csv"))
        if not cols.get("step", np.zeros(0)).size:
            note(f"sizes: {name}: agglomerates.csv has no rows")
            continue
        steps, h = size_history(cols)
        t = h["time"] * 1e3
        line, = a_n.plot(t, h["count"], label=name)
        a_mean.plot(t, h["mean"], color=line.get_color())
        a_max.plot(t, h["largest"], color=line.get_color())
        final = cols["size"][cols["step"] == steps[-1]].astype(int)
        counts = np.bincount(final)
        sizes = np.flatnonzero(counts)
        a_hist.plot(sizes, counts[sizes], "o-", color=line.get_color(), label=name)
        largest_final.append(int(final.max()))
        print(f"{name}: step {int(steps[-1])}: {int(h['count'][-1])} agglomerates of size >= 2, mean size "
              f"{h['mean'][-1]:.3g}, largest {int(h['largest'][-1])}, "
              f"{int(counts[1]) if counts.size > 1 else 0} singles")
    a_n.set_ylabel("agglomerates (size >= 2)")
    a_mean.set_ylabel("mean size of the agglomerates (size >= 2)")
    a_max.set_ylabel("largest agglomerate (particles)")
    for ax in (a_n, a_mean, a_max):
        ax.set_xlabel("time [ms]")
    a_hist.set_xlabel("agglomerate size (particles; 1 = single)")
    a_hist.set_ylabel("number at the last report")
    if max(largest_final, default=0) > 30:
        a_hist.set_xscale("log")
    else:
        a_hist.xaxis.get_major_locator().set_params(integer=True)
    legend(a_n, fontsize=8)
    fig.suptitle("Agglomerate sizes (agglomerates.csv)")
    fig.tight_layout()
    save(fig, args.output)


def cmd_s10(args, study):
    names = select(study, "s10", args.cases or [curved_name(k) for k, *_ in CURVED_CASES], ["run.h5"])
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3.6 * len(names)), squeeze=False)
    for k, name in enumerate(names):
        ax = axes[k][0]
        run = study.file(name, "run.h5")
        frames = particle_frames(run)
        with h5py.File(run, "r") as f:
            dx = float(f.attrs["dx"])
            origin = np.asarray(f.attrs["origin"], dtype=float)
            fields = sorted(f["fields"].keys(), key=int) if "fields" in f else []
            solid = np.asarray(f["fields"][fields[0]]["solid_fraction"]) if fields else None
        if solid is not None:  # the channel's walls: cells solid across the whole width in y
            wall = solid.min(axis=1) >= 0.5
            nz, nx = wall.shape
            ax.imshow(wall, origin="lower", extent=(0, nx * dx * UM, 0, nz * dx * UM), cmap="Greys", vmin=0,
                      vmax=2.5, interpolation="nearest")
        if not frames:
            note(f"s10: {name}: run.h5 holds no particle frame")
            continue
        step, time, fr = frames[-1]
        labels = frame_labels(fr, name)
        if labels is None:
            continue
        face, edge, sizes = agglomerate_colours(labels, fr.get("wall_contact"))
        rel = (fr["position"] - origin) * UM
        discs(ax, rel[:, 0], rel[:, 2], 2 * fr["radius"] * UM, face, edge)
        ax.set_aspect("equal")
        ax.set_xlabel("x [um] (flow)")
        ax.set_ylabel("z [um]")
        table = {curved_name(c): (a, g, rf) for c, a, g, rf in CURVED_CASES}
        label = (f"open angle {table[name][0]} deg, G {table[name][1]} MPa/m, R_F {table[name][2]}"
                 if name in table else "")
        walls = int(np.sum(fr["wall_contact"])) if "wall_contact" in fr else 0
        ax.set_title(f"{name}: {label}\nstep {step} (t = {time * 1e3:.3g} ms): {len(labels)} particles, "
                     f"{int(np.sum(sizes >= 2))} agglomerates (largest {int(sizes.max())}), {walls} touching a wall",
                     fontsize=9)
        print(f"{name}: step {step}, t = {time * 1e3:.3g} ms, {int(np.sum(sizes >= 2))} agglomerates of size >= 2, "
              f"largest {int(sizes.max())}, {int(np.sum(sizes == 1))} singles, {walls} particles touching a wall")
    fig.suptitle("Fig. S10: the curved channels' particles at the last frame (x-z; singles grey, black edge: "
                 "touching a wall)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.99))
    save(fig, args.output)


def all_particle_frames(path):
    """Every particle frame of run.h5 with particles: [(time, positions [N][3])]."""
    out = []
    with h5py.File(path, "r") as f:
        for key in sorted(f.get("particles", {}).keys(), key=int):
            g = f["particles"][key]
            if "position" in g and g["position"].shape[0] > 0:
                out.append((float(g.attrs["time"]), np.asarray(g["position"])))
    return out


def settled_from(t, x, sd, window=5):
    """The first time from which the running mean of x over `window` frames stays within 2 sd of
    the mean of the last quarter of the run (nan: not settled)."""
    if len(x) < 2 * window:
        return math.nan
    final = np.mean(x[-max(window, len(x) // 4):])
    run = np.convolve(x, np.ones(window) / window, mode="valid")
    outside = np.flatnonzero(np.abs(run - final) > 2 * sd)
    if outside.size == 0:
        return t[window - 1]
    k = outside[-1] + 1 + window - 1
    return t[k] if k < len(t) - len(x) // 4 else math.nan


def cmd_settling(args, study):
    names = select(study, "settling", args.cases or [duct_name(k) for k in range(1, 11)], ["run.h5"])
    fig, (a_band, a_mean) = plt.subplots(1, 2, figsize=(12, 4.5))
    for name in names:
        s = DuctSetup(study, name)
        frames = all_particle_frames(study.file(name, "run.h5"))
        if len(frames) < 2:
            note(f"settling: {name}: fewer than two particle frames")
            continue
        h = 0.5 * s.width_y
        t = np.array([fr[0] for fr in frames]) * 1e3
        r = [s.distance(fr[1]) / h for fr in frames]
        band = np.array([np.mean((x >= 0.3) & (x <= 0.7)) for x in r])
        mean = np.array([np.mean(x) for x in r])
        n = len(r[-1])
        # Sampling noise of one frame: binomial for the band fraction, sd / sqrt(N) for the mean.
        sd_band = math.sqrt(max(band[-1] * (1 - band[-1]), 1e-12) / n)
        sd_mean = float(np.std(r[-1])) / math.sqrt(n)
        line, = a_band.plot(t, band, label=name)
        a_mean.plot(t, mean, color=line.get_color())
        tb, tm = settled_from(t, band, sd_band), settled_from(t, mean, sd_mean)
        print(f"{name}: {len(frames)} frames to t = {t[-1]:.3g} ms; band fraction {band[-1]:.3f} "
              f"(settled from {tb:.3g} ms), mean r/H {mean[-1]:.3f} (settled from {tm:.3g} ms)")
    a_band.set_ylabel("fraction of particles at 0.3H-0.7H")
    a_mean.set_ylabel("mean r / H")
    for ax in (a_band, a_mean):
        ax.set_xlabel("time [ms]")
    legend(a_band, fontsize=8)
    fig.suptitle("Lateral distribution against time (settled: running mean of 5 frames within 2 sd of the last quarter's)")
    fig.tight_layout()
    save(fig, args.output)


COMMANDS = {"fig7": cmd_fig7, "fig8": cmd_fig8, "map": cmd_map, "fig10": cmd_fig10, "fig12": cmd_fig12,
            "sizes": cmd_sizes, "settling": cmd_settling, "s10": cmd_s10}


def parser():
    ap = argparse.ArgumentParser(prog="plot_paper.py", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Subcommand help: plot_paper.py SUBCOMMAND --help")
    sub = ap.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")

    def add(name, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--study", required=True, metavar="DIR", help="study directory (holds study.json)")
        p.add_argument("-o", "--output", metavar="PNG", help=f"output PNG (default DIR/{name}.png)")
        p.add_argument("--cases", nargs="+", metavar="NAME", help="case names instead of the figure's own")
        return p

    p = add("fig7", "Fig. 7: cross-section positions and r/H histogram of duct_case1-3")
    p.add_argument("--frames", type=int, default=1, metavar="K", help="overlay the last K particle frames (default 1)")
    add("fig8", "Fig. 8: duct_case4-10 coloured by agglomerate, cross-section and side view of the last frame")
    p = add("map", "Fig. 9 / S4 / S5 with S6's points: stable aggregation distribution map")
    p.add_argument("--group", choices=sorted(MAP_GROUPS), required=True,
                   help="gamma: cases 8, 9, 10 (Fig. 9); re: 4, 6, 9 (Fig. S4); cp: 5, 6, 7 (Fig. S5)")
    p.add_argument("--diagonal", action="store_true",
                   help="also draw the limits from the diagonal profile (the corner direction), for comparison")
    p = add("fig10", "Fig. 10: clean curved-channel flow per open angle (tools/plot_channel_flow.py)")
    p.add_argument("--low", type=float, default=0.1, help="low-velocity threshold, fraction of the peak (default 0.1)")
    p = add("fig12", "Fig. 12: v/v0 against time for curved_case1-7, panels by R_F")
    p.add_argument("--v0", choices=("same", "last"), default="same",
                   help="v0: the clean companion's mean_ux at the same steps (default) or its last value")
    add("sizes", "agglomerate sizes against time and the final size histogram (agglomerates.csv)")
    add("settling", "when the lateral distribution stops changing: band fraction and mean r/H against time")
    add("s10", "Fig. S10: the curved channels' particles at the last frame, by agglomerate, with the walls")
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    if args.output is None:
        stem = f"map_{args.group}" if args.command == "map" else args.command
        args.output = os.path.join(args.study, stem + ".png")
    try:
        study = Study(args.study)
        COMMANDS[args.command](args, study)
    except NoCases as e:
        print(f"plot_paper: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
