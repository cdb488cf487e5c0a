#!/usr/bin/python3
"""The paper's study pipelines end to end on reduced cases: the shipped scenes run by
tools/study.py (a 40 um duct of Table 5's case 9 for 300 steps; Table 6's case 7 (the straight slot) for 60 steps
with its clean companion) and read out by tools/plot_paper.py from the coordinator's real output.

    /usr/bin/python3 tests/study/test_pipeline.py [--build DIR]

Asserts what the read-out is made of rather than physics (the cases are far too short for
that): the agglomerate table of every report matches the particle frame's labels where the two
meet, each figure command writes its PNG, and the map's count of members outside the stable band
is the one its own limit functions give for the table's points. Some 30 s on 2 cores.
"""
import argparse
import csv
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

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
TOOLS = os.path.join(ROOT, "tools")
sys.path.insert(0, TOOLS)
import paper_duct  # noqa: E402
import study  # noqa: E402

BUILD = None
DUCT = "duct_case9-domain.size.x=4e-05-output.particle_interval=50-output.report_interval=50"
CURVED = "curved_case7-output.report_interval=10-output.particle_interval=20"


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class PipelineTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        try:
            cls.build = os.path.dirname(study.find_coordinator(BUILD))
        except study.StudyError as e:
            raise unittest.SkipTest(str(e))
        cls.tmp = tempfile.mkdtemp(prefix="lbmdem-pipeline-")
        cls.duct = os.path.join(cls.tmp, "duct")
        cls.curved = os.path.join(cls.tmp, "curved")
        for out, extra in ((cls.duct, ["--steps", "300", "--sweep", "domain.size.x=4e-05",
                                       "--sweep", "output.particle_interval=50", "--sweep", "output.report_interval=50",
                                       os.path.join(ROOT, "scenes", "paper", "duct_case9.pbtxt")]),
                           (cls.curved, ["--steps", "60", "--clean", "--sweep", "output.report_interval=10",
                                         "--sweep", "output.particle_interval=20",
                                         os.path.join(ROOT, "scenes", "paper", "curved_case7.pbtxt")])):
            r = subprocess.run([sys.executable, os.path.join(TOOLS, "study.py"), "run", "--out", out, "--build",
                                cls.build, "--progress", "5", *extra], capture_output=True, text=True, timeout=300)
            if r.returncode != 0:
                raise AssertionError(f"study.py failed ({r.returncode}):\n{r.stderr}")

    @classmethod
    def tearDownClass(cls):
        if not os.environ.get("LBMDEM_KEEP_TEST_OUTPUT"):
            shutil.rmtree(cls.tmp, ignore_errors=True)

    def plot(self, study_dir, *args):
        png = os.path.join(self.tmp, "_".join(args[:1] + args[2:3]) + ".png")
        r = subprocess.run([sys.executable, os.path.join(TOOLS, "plot_paper.py"), *args, "--study", study_dir,
                            "-o", png], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertGreater(os.path.getsize(png), 10000, png)
        return r.stdout

    def test_the_table_and_the_frames_agree(self):
        run = os.path.join(self.duct, DUCT)
        table = rows(os.path.join(run, "agglomerates.csv"))
        with h5py.File(os.path.join(run, "run.h5"), "r") as f:
            frames = {int(k): f["particles"][k] for k in f["particles"]}
            self.assertEqual(sorted(frames), list(range(0, 301, 50)))
            n = frames[300]["id"].shape[0]
            # 1 % of the 40 x 58 x 58 duct's fluid cells: round(1.3456e-13 / 6.545e-17) = 21.
            self.assertEqual(n, 21)
            self.assertEqual(list(f.attrs["centreline_point"]), [2e-05, 2.9e-05, 2.9e-05])
            self.assertEqual(int(f.attrs["centreline_axis"]), 0)
            reports = sorted({int(r["step"]) for r in table})
            checked = 0
            self.assertEqual(reports[-1], 300)
            for step in reports:
                if step not in frames:
                    continue
                g = frames[step]
                sizes = np.bincount(np.asarray(g["agglomerate"]))
                here = [r for r in table if int(r["step"]) == step]
                self.assertEqual([int(r["size"]) for r in here], list(sizes), f"step {step}")
                self.assertEqual(sum(int(r["wall_members"]) for r in here), int(np.sum(g["wall_contact"])))
                # As many agglomerates as the contact graph has components (union-find).
                ids = list(np.asarray(g["id"]))
                parent = list(range(len(ids)))

                def root(i):
                    while parent[i] != i:
                        parent[i] = parent[parent[i]]
                        i = parent[i]
                    return i
                for a, b in np.asarray(g["contact_pairs"]).reshape(-1, 2):
                    parent[root(ids.index(a))] = root(ids.index(b))
                self.assertEqual(len({root(i) for i in range(len(ids))}), len(here), f"step {step}")
                checked += 1
        self.assertGreater(checked, 3)

    def test_every_duct_figure_is_drawn(self):
        self.plot(self.duct, "fig7", "--cases", DUCT)
        self.plot(self.duct, "fig8", "--cases", DUCT)
        self.plot(self.duct, "sizes", "--cases", DUCT)
        self.plot(self.duct, "settling", "--cases", DUCT)
        out = self.plot(self.duct, "map", "--group", "gamma", "--cases", DUCT)
        # The map's count against the limits of paper_duct for the last report's agglomerates.
        last = [r for r in rows(os.path.join(self.duct, DUCT, "agglomerates.csv")) if int(r["step"]) == 300]
        outside = 0
        cap = paper_duct.member_distance_cap(58e-6, 58e-6, 2.5e-6)  # centres beyond it are not judged
        for r in last:
            c = float(r["box_distance"])
            if int(r["size"]) < 2 or c > cap:
                continue
            lo, hi = paper_duct.stable_limits(c, 10e6, 1e-3, 3e-3, 58e-6, 58e-6, 2.5e-6)
            for s in (float(r["far_distance"]), float(r["near_distance"])):
                outside += not (lo[0] <= s <= hi[0])
        self.assertIn(f"outside the stable band: {outside} (", out)

    def test_the_curved_channel_and_its_clean_flow(self):
        index = study.load_index(self.curved)
        names = {c["name"]: c for c in index["cases"]}
        self.assertEqual(names[CURVED]["clean"], CURVED + ".clean")
        self.assertEqual(names[CURVED + ".clean"]["status"], "done")
        t, ratio = study.v_over_v0(self.curved, CURVED)
        self.assertEqual(len(t), len(ratio))
        self.assertGreater(len(t), 5)
        # Particles at rest in a fluid at rest: v and v0 grow from 0 together, the particles
        # taking momentum from the fluid; v/v0 is below 1 and positive once the flow has started.
        self.assertTrue(np.all((np.asarray(ratio[1:]) > 0) & (np.asarray(ratio[1:]) <= 1)), ratio)
        self.plot(self.curved, "fig12", "--cases", CURVED)
        out = self.plot(self.curved, "s10", "--cases", CURVED)
        self.assertIn(f"{CURVED}: step 60", out)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--build", metavar="DIR")
    known, rest = ap.parse_known_args()
    if known.build:
        BUILD = os.path.abspath(known.build)
    unittest.main(argv=[sys.argv[0]] + rest)
