#!/usr/bin/python3
"""Tests of tools/plot_paper.py on a synthetic study directory (study.json, scene copies, run.h5,
series.csv and agglomerates.csv with the coordinator's column names), written with h5py here.

  /usr/bin/python3 tests/study/test_plot_paper.py [--build DIR]   (DIR unused; a few seconds)

Checks that every subcommand writes a non-empty PNG, that partial studies plot with notes and an
empty one exits 2, and that the map counts the member points outside the stable band right for
points placed on either side of the limit curves.
"""
import argparse
import contextlib
import csv
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import h5py
import numpy as np

TOOLS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools")
sys.path.insert(0, TOOLS)
import paper_duct  # noqa: E402
import plot_paper  # noqa: E402

UM = 1e-6
LX, W, R = 200e-6, 58e-6, 2.5e-6
MU = 1e-3
SERIES = ("step,time,mean_ux,mean_uy,mean_uz,max_fluid_speed,particles,mean_x,mean_y,mean_z,mean_vx,mean_vy,"
          "mean_vz,kinetic_energy,max_overlap_ratio,agglomerates,largest_agglomerate,wall_seconds,mlups").split(",")
AGGLOMERATES = ("step,time,agglomerate,size,centre_x,centre_y,centre_z,box_x,box_y,box_z,box_distance,far_id,"
                "far_distance,near_id,near_distance,wall_members").split(",")
DT = 5e-8
STEPS = (0, 500, 1000)


def duct_scene(k):
    g, gamma, cp, _ = plot_paper.TABLE5[k]
    adhesion = f"surface_energy: {gamma * 1e-3:g}" if gamma else ""
    return f"""name: "duct_case{k}"
domain {{ size {{ x: {LX:g} y: {W:g} z: {W:g} }} periodic_x: true }}
fluid {{ density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient {{ x: {g * 1e6:g} }} }}
particles {{
  contact_model: JKR youngs_modulus: 0.99e9 poisson_ratio: 0.31 {adhesion}
  restitution: 0.6 friction: 0.3 critical_rolling_angle: 0.01
  fill {{ volume_fraction: {cp / 100:g} radius: {R:g} density: 1400 seed: 1 }}
}}
time {{ steps: 1000 }}
"""


def curved_scene(name, g):
    return f"""name: "{name}"
domain {{ size {{ x: 130e-6 y: 30e-6 z: 127e-6 }} periodic_x: true periodic_y: true }}
fluid {{ density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient {{ x: {g * 1e6:g} }} }}
time {{ steps: 1000 }}
"""


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([r.get(h, 0) for h in header])


def duct_particles(rng, n):
    """n particles in the duct: a triple and a pair of touching particles (labels 0 and 1), the
    rest singles at least 3r apart from every other (periodic in x), the last one on the z- wall."""
    pos = [np.array(p) * UM for p in ((20, 20, 29), (25, 20, 29), (30, 20, 29), (100, 40, 20), (105, 40, 20))]
    while len(pos) < n:
        p = np.array([rng.uniform(0, LX), rng.uniform(R, W - R), rng.uniform(R, W - R)])
        if len(pos) == n - 1:
            p[2] = R
        d = np.array(pos) - p
        d[:, 0] -= LX * np.round(d[:, 0] / LX)
        if np.linalg.norm(d, axis=1).min() > 3 * R:
            pos.append(p)
    labels = np.concatenate([[0, 0, 0, 1, 1], np.arange(2, n - 3)]).astype(np.int64)
    return np.array(pos), labels


def write_run_h5(path, scene_text, frames, fields=None, labels=True):
    with h5py.File(path, "w") as f:
        f.attrs["dx"] = 1e-6
        f.attrs["dt"] = DT
        f.attrs["rho0"] = 1000.0
        f.attrs["nx"], f.attrs["ny"], f.attrs["nz"] = 200, 58, 58
        f.attrs["origin"] = np.zeros(3)
        f.attrs["scene"] = scene_text
        f.attrs["centreline_point"] = np.array([0.0, W / 2, W / 2])
        f.attrs["centreline_axis"] = 0
        for step, (pos, lab) in frames.items():
            g = f.create_group(f"particles/{step:010d}")
            g.attrs["step"], g.attrs["time"] = step, step * DT
            n = len(pos)
            g["id"] = np.arange(n, dtype=np.int64)
            g["radius"] = np.full(n, R)
            g["position"] = pos
            g["velocity"] = np.zeros((n, 3))
            if labels:
                g["agglomerate"] = lab
                g["wall_contact"] = (pos[:, 2] < R * 1.01).astype(np.uint8)
        if fields is not None:
            step, vel = fields
            g = f.create_group(f"fields/{step:010d}")
            g.attrs["step"], g.attrs["time"] = step, step * DT
            g["velocity"] = vel
            g["density"] = np.full(vel.shape[:3], 1000.0)
            g["solid_fraction"] = np.zeros(vel.shape[:3])


def limits(c_um, case=9):
    g, gamma, _, _ = plot_paper.TABLE5[case]
    lo, up = paper_duct.stable_limits(np.array([c_um * UM]), g * 1e6, MU, gamma * 1e-3, W, W, R)
    return lo[0] / UM, up[0] / UM


def map_rows_case9():
    """Rows for duct_case9 (G 10 MPa/m, gamma 3 mJ/m^2) with known positions on the map: at the
    last report (step 1000) 4 agglomerates of size >= 2, 8 far/near points, 3 outside the band
    (2 above the upper limit, 1 below the lower); an earlier report and singles that must not count."""
    rows = []

    def row(step, k, size, c, far, near):
        rows.append({"step": step, "time": step * DT, "agglomerate": k, "size": size, "box_distance": c * UM,
                     "far_distance": far * UM, "near_distance": near * UM, "centre_y": W / 2 + c * UM,
                     "centre_z": W / 2, "box_y": W / 2 + c * UM, "box_z": W / 2})

    # step 500: far outside, must be ignored (not the last report)
    row(500, 0, 5, 5.0, limits(5.0)[1] + 3, 0.5)
    # step 1000
    lo5, up5 = limits(5.0)      # s_lo = 0 (near the centre within dU_crit), s_up ~ 17.5 um
    lo10, up10 = limits(10.0)
    lo15, up15 = limits(15.0)
    lo20, up20 = limits(20.0)   # s_lo ~ 11.4 um
    assert lo5 == 0 and lo10 == 0 and lo15 == 0 and lo20 > 5 and up20 < 26.5 - 0.5
    row(1000, 0, 4, 20.0, up20 - 0.5, lo20 - 0.5)  # far inside, near BELOW the lower limit
    row(1000, 1, 3, 5.0, up5 - 0.5, 1.0)            # both inside
    row(1000, 2, 2, 10.0, up10 + 0.5, 5.0)          # far ABOVE the upper limit
    row(1000, 3, 2, 15.0, up15 + 0.5, 10.0)         # far ABOVE the upper limit
    for k in range(4, 9):                           # singles: far = near = c, never counted
        row(1000, k, 1, 3.0 * k, 3.0 * k + 20, 3.0 * k + 20)
    return rows


def make_study(root, duct=range(1, 11), curved=range(1, 8), skip_files=(), no_labels=()):
    rng = np.random.default_rng(7)
    os.makedirs(os.path.join(root, "scenes"))
    cases = []

    def add(name, text, clean=None, clean_of=None):
        scene = os.path.join("scenes", name + ".pbtxt")
        with open(os.path.join(root, scene), "w") as f:
            f.write(text)
        os.makedirs(os.path.join(root, "runs", name))
        cases.append({"name": name, "scene": "scenes/paper/" + name + ".pbtxt", "scene_copy": scene,
                      "out": os.path.join("runs", name), "clean": clean, "clean_of": clean_of, "status": "done"})
        return os.path.join(root, "runs", name)

    for k in duct:
        name = f"duct_case{k}"
        text = duct_scene(k)
        d = add(name, text)
        frames = {s: duct_particles(rng, 24) for s in STEPS}
        write_run_h5(os.path.join(d, "run.h5"), text, frames, labels=name not in no_labels)
        write_csv(os.path.join(d, "series.csv"), SERIES,
                  [{"step": s, "time": s * DT, "mean_ux": 0.1, "particles": 24} for s in STEPS])
        if k == 9:
            rows = map_rows_case9()
        else:
            rows = []
            for s in STEPS:
                pos, lab = frames[s]
                for a in range(lab.max() + 1):
                    idx = np.flatnonzero(lab == a)
                    dist = np.hypot(pos[idx, 1] - W / 2, pos[idx, 2] - W / 2)
                    rows.append({"step": s, "time": s * DT, "agglomerate": a, "size": idx.size,
                                 "box_distance": dist.mean(), "far_distance": dist.max(),
                                 "near_distance": dist.min()})
        write_csv(os.path.join(d, "agglomerates.csv"), AGGLOMERATES, rows)
    for c, alpha, g, rf in plot_paper.CURVED_CASES:
        if c not in curved:
            continue
        name, clean = f"curved_case{c}", f"curved_case{c}.clean"
        steps = np.arange(0, 10001, 1000)
        d = add(name, curved_scene(name, g), clean=clean)
        # v = v0 (1 - 0.1 step / 10000): v/v0 ends at 0.9
        write_csv(os.path.join(d, "series.csv"), SERIES,
                  [{"step": s, "time": s * DT, "mean_ux": 0.05 * (1 - 0.1 * s / 10000)} for s in steps])
        dc = add(clean, curved_scene(clean, g), clean_of=name)
        # the clean flow: 0 at step 0 (fluid at rest, dropped), 0.05 after
        write_csv(os.path.join(dc, "series.csv"), SERIES,
                  [{"step": s, "time": s * DT, "mean_ux": 0.05 if s else 0.0} for s in steps])
        nz, ny, nx = 14, 4, 16
        vel = np.zeros((nz, ny, nx, 3))
        z = np.arange(nz)
        prof = np.where((z >= 2) & (z < 12), (z - 1.5) * (12 - 0.5 - z), 0.0)
        vel[..., 0] = prof[:, None, None] * (1 + 0.2 * np.sin(np.arange(nx) / 3.0))[None, None, :] * 1e-3
        write_run_h5(os.path.join(dc, "run.h5"), curved_scene(clean, g), {}, fields=(10000, vel))
    for name, rel in skip_files:
        os.remove(os.path.join(root, "runs", name, rel))
    with open(os.path.join(root, "study.json"), "w") as f:
        json.dump({"cases": cases}, f, indent=1)


def run(argv):
    """plot_paper.main in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = plot_paper.main(argv)
        except SystemExit as e:
            rc = e.code
    return rc, out.getvalue(), err.getvalue()


class PlotPaper(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="test_plot_paper_")
        cls.study = os.path.join(cls.tmp, "full")
        make_study(cls.study, no_labels=("duct_case7",))

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def assert_png(self, path):
        self.assertTrue(os.path.isfile(path), path)
        with open(path, "rb") as f:
            head = f.read(8)
        self.assertEqual(head, b"\x89PNG\r\n\x1a\n")
        self.assertGreater(os.path.getsize(path), 5000)

    def plot(self, *argv, expect=0):
        rc, out, err = run(list(argv))
        self.assertEqual(rc, expect, f"argv {argv}\nstdout:\n{out}\nstderr:\n{err}")
        return out, err

    def test_fig7(self):
        png = os.path.join(self.tmp, "fig7.png")
        out, _ = self.plot("fig7", "--study", self.study, "-o", png, "--frames", "2")
        self.assert_png(png)
        self.assertEqual(len(re.findall(r"duct_case\d: .* at 0.3H-0.7H", out)), 3, out)
        self.assertIn("48 positions from 2 frame(s)", out)

    def test_fig8(self):
        png = os.path.join(self.tmp, "fig8.png")
        out, err = self.plot("fig8", "--study", self.study, "-o", png)
        self.assert_png(png)
        # every case with labels: the triple and the pair; case 7's frame has none: skipped, said so
        self.assertEqual(out.count("2 agglomerates of size >= 2, largest 3, 19 singles"), 6, out)
        self.assertNotIn("duct_case7: step", out)
        self.assertIn("duct_case7: the particle frame has no agglomerate labels", err)

    def test_map_counts_points_outside(self):
        png = os.path.join(self.tmp, "map_gamma.png")
        out, _ = self.plot("map", "--group", "gamma", "--study", self.study, "-o", png, "--diagonal")
        self.assert_png(png)
        line = next(ln for ln in out.splitlines() if ln.startswith("duct_case9:"))
        self.assertIn("step 1000: 4 agglomerates of size >= 2, 8 member points", line)
        self.assertIn("outside the stable band: 3 (above the upper limit 2, below the lower 1)", line)
        self.assertIn("beyond the map (> W/2 - r) 0", line)

    def test_map_counts_direct(self):
        # The same points through map_counts, and each point moved across its curve flips.
        setup = plot_paper.DuctSetup(plot_paper.Study(self.study), "duct_case9")
        self.assertEqual((setup.G, setup.gamma, setup.radius, setup.width_y), (1e7, 3e-3, R, W))
        rows = [r for r in map_rows_case9() if r["step"] == 1000]
        cols = {k: np.array([r[k] for r in rows], float) for k in ("size", "box_distance", "far_distance",
                                                                   "near_distance")}
        m = plot_paper.map_counts(setup, cols)
        self.assertEqual((m["agglomerates"], m["outside"], m["above"], m["below"]), (4, 3, 2, 1))
        cols["far_distance"][2] -= 1.0 * UM  # c = 10 um: 0.5 um above -> 0.5 um below the upper limit
        cols["near_distance"][0] += 1.0 * UM  # c = 20 um: 0.5 um below -> 0.5 um above the lower limit
        m = plot_paper.map_counts(setup, cols)
        self.assertEqual((m["outside"], m["above"], m["below"]), (1, 1, 0))

    def test_map_other_groups(self):
        for group in ("re", "cp"):
            out, _ = self.plot("map", "--group", group, "--study", self.study)
            self.assert_png(os.path.join(self.study, f"map_{group}.png"))
            self.assertEqual(len(re.findall(r"outside the stable band: \d+", out)), 3, out)

    def test_fig10(self):
        png = os.path.join(self.tmp, "fig10.png")
        out, _ = self.plot("fig10", "--study", self.study, "-o", png)
        self.assert_png(png)
        self.assertEqual(out.count("low region"), 4, out)  # plot_channel_flow's line, once per angle

    def test_fig12(self):
        png = os.path.join(self.tmp, "fig12.png")
        out, err = self.plot("fig12", "--study", self.study, "-o", png)
        self.assert_png(png)
        # 11 reports, step 0 not finite (clean flow at rest): 10 points ending at 0.9, whether
        # tools/study.py's v_over_v0 or plot_paper's own computation gave them
        self.assertEqual(out.count("10 points, last 0.9000"), 7, out + err)
        out, _ = self.plot("fig12", "--study", self.study, "-o", png, "--v0", "last")
        self.assertEqual(out.count("11 points, last 0.9000"), 7, out)

    def test_sizes(self):
        png = os.path.join(self.tmp, "sizes.png")
        out, _ = self.plot("sizes", "--study", self.study, "-o", png)
        self.assert_png(png)
        # default: the duct cases with adhesion, 4-10
        self.assertEqual(sorted(re.findall(r"^(duct_case\d+):", out, re.M)),
                         sorted(f"duct_case{k}" for k in range(4, 11)))
        self.assertIn("duct_case9: step 1000: 4 agglomerates of size >= 2, mean size 2.75, largest 4, 5 singles", out)

    def test_partial_study(self):
        root = os.path.join(self.tmp, "partial")
        make_study(root, duct=(1, 3, 8), curved=(1, 2), skip_files=[("duct_case3", "run.h5")])
        out, err = self.plot("fig7", "--study", root)
        self.assert_png(os.path.join(root, "fig7.png"))
        self.assertIn("skipping duct_case2: not in", err)
        self.assertIn("skipping duct_case3: no run.h5", err)
        out, err = self.plot("map", "--group", "gamma", "--study", root)
        self.assert_png(os.path.join(root, "map_gamma.png"))
        self.assertIn("skipping duct_case9", err)
        out, err = self.plot("fig10", "--study", root)
        self.assert_png(os.path.join(root, "fig10.png"))
        self.assertIn("skipping the 90 deg channel", err)
        # none of a subcommand's cases: exit 2 with a message
        curved_only = os.path.join(self.tmp, "curved_only")
        make_study(curved_only, duct=(), curved=(1,))
        for cmd in (["fig7"], ["fig8"], ["map", "--group", "re"], ["sizes"]):
            _, err = self.plot(*cmd, "--study", curved_only, expect=2)
            self.assertRegex(err, rf"plot_paper: {cmd[0]}: (none of its cases|no duct case)", cmd)
        duct_only = os.path.join(self.tmp, "duct_only")
        make_study(duct_only, duct=(1,), curved=())
        for cmd in ("fig10", "fig12"):
            _, err = self.plot(cmd, "--study", duct_only, expect=2)
            self.assertIn(f"plot_paper: {cmd}: ", err)
        _, err = self.plot("fig7", "--study", os.path.join(self.tmp, "nowhere"), expect=2)
        self.assertIn("study.json not found", err)

    def test_cli_help(self):
        r = subprocess.run([sys.executable, os.path.join(TOOLS, "plot_paper.py"), "map", "--help"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("--group", r.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="build directory (unused)")
    args, rest = ap.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest)


if __name__ == "__main__":
    main()
