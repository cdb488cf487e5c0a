#!/usr/bin/python3
"""Tests of the study runner, tools/study.py, against the real coordinator.

    /usr/bin/python3 tests/study/test_study_runner.py [--build DIR] [unittest options]

The build directory: --build DIR, else $LBMDEM_BUILD, else the runner's own default (build-release/
or build/ at the repository root); without a coordinator the tests that run it are skipped. The
scenes are tiny (a 10 x 8 x 8 periodic channel, two spheres in a 16 x 12 x 12 duct, a 24 x 16 x 16
channel long enough to be interrupted); the whole file takes some 10-20 s on 2 cores.
Needs Debian's python3-protobuf and python3-numpy.
"""
import argparse
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
STUDY = os.path.join(ROOT, "tools", "study.py")
sys.path.insert(0, os.path.join(ROOT, "tools"))
import scene_proto  # noqa: E402
import study  # noqa: E402

BUILD = None  # from --build, set in __main__

# A periodic channel of 10 x 8 x 8 cells driven by a pressure gradient (fluid only).
CHANNEL = """name: "tiny channel"
domain { size { x: 10e-6 y: 8e-6 z: 8e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient { x: 1e6 } }
time { %s }
output { report_interval: 10 write_initial: false }
"""
# Two free spheres carried through a duct (coupled: both servers).
PAIR = """name: "two spheres in a duct"
domain { size { x: 16e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { radius: 2.5e-6 density: 1200 position { x: 4e-6 y: 6e-6 z: 6e-6 } }
  particle { radius: 2.5e-6 density: 1200 position { x: 11e-6 y: 6e-6 z: 6e-6 } }
}
time { steps: 200 }
output { report_interval: 20 write_initial: false }
"""
# Long enough (a few seconds) to be interrupted after its first checkpoints; its own thread count.
LONG_STEPS = 30000
LONG = """name: "long channel"
domain { size { x: 24e-6 y: 16e-6 z: 16e-6 } periodic_x: true }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.65 pressure_gradient { x: 1e6 } threads: 1 }
time { steps: %d }
output { report_interval: 500 write_initial: false }
""" % LONG_STEPS
# series.csv columns that time the run rather than describe it: they differ between any two runs.
TIMING_COLUMNS = {"wall_seconds", "mlups"}


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def read_text(path):
    with open(path) as f:
        return f.read()


def files_and_mtimes(top):
    out = {}
    for d, _, names in os.walk(top):
        for n in names:
            p = os.path.join(d, n)
            out[os.path.relpath(p, top)] = os.stat(p).st_mtime_ns
    return out


class StudyRunnerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        try:
            cls.coordinator = study.find_coordinator(BUILD)
        except study.StudyError as e:
            raise unittest.SkipTest(str(e))
        cls.build = os.path.dirname(cls.coordinator)
        cls.tmp = tempfile.mkdtemp(prefix="lbmdem-study-test-")
        for name, text in (("chan.pbtxt", CHANNEL % "steps: 200"), ("chand.pbtxt", CHANNEL % "duration: 1e-5"),
                           ("pair.pbtxt", PAIR), ("long.pbtxt", LONG)):
            with open(os.path.join(cls.tmp, name), "w") as f:
                f.write(text)

    @classmethod
    def tearDownClass(cls):
        if not os.environ.get("LBMDEM_KEEP_TEST_OUTPUT"):
            shutil.rmtree(cls.tmp, ignore_errors=True)

    def run_study(self, *args, timeout=120):
        """study.py ARGS (a run gets --build and fast progress) in the temporary directory."""
        extra = ["--build", self.build, "--progress", "0.5"] if args[0] == "run" else []
        return subprocess.run([sys.executable, STUDY, *args, *extra], cwd=self.tmp, capture_output=True,
                              text=True, timeout=timeout)

    def index(self, study_dir):
        with open(os.path.join(self.tmp, study_dir, "study.json")) as f:
            return json.load(f)

    def summary(self, study_dir, case):
        with open(os.path.join(self.tmp, study_dir, case, "summary.json")) as f:
            return json.load(f)

    def copy(self, study_dir, rec):
        return scene_proto.load_scene(os.path.join(self.tmp, study_dir, rec["scene_copy"]))

    # -----------------------------------------------------------------------------------------

    def test_run_with_clean_companions_then_skip_done_cases(self):
        r = self.run_study("run", "--out", "s1", "--clean", "--jobs", "2", "chan.pbtxt", "pair.pbtxt")
        self.assertEqual(r.returncode, 0, r.stderr)
        index = self.index("s1")
        self.assertEqual(index["study"], "s1")
        self.assertEqual(index["command"][1:6], ["run", "--out", "s1", "--clean", "--jobs"])
        cases = {c["name"]: c for c in index["cases"]}
        self.assertEqual([c["name"] for c in index["cases"]], ["chan", "pair", "pair.clean"])
        for c in cases.values():
            self.assertEqual((c["status"], c["exit_code"], c["steps"]), ("done", 0, 200), c)
            self.assertEqual(c["out"], c["name"])
            self.assertEqual(self.summary("s1", c["name"])["status"], "done")
            self.assertEqual(self.summary("s1", c["name"])["steps"], "200")
            self.assertGreater(c["wall_seconds"], 0)
            self.assertTrue(c["started"] and c["finished"])
            # --jobs 2: the fluid threads of each copy share the cores.
            self.assertEqual(self.copy("s1", c).fluid.threads, max(1, study.cpu_count() // 2))
        self.assertEqual(cases["chan"]["scene"], "chan.pbtxt")
        self.assertEqual(cases["pair"]["scene_copy"], os.path.join("scenes", "pair.pbtxt"))

        # The pairing: a fluid-only case is its own clean flow; the coupled one has a companion.
        self.assertEqual((cases["chan"]["clean"], cases["chan"]["clean_of"]), ("chan", None))
        self.assertEqual((cases["pair"]["clean"], cases["pair"]["clean_of"]), ("pair.clean", None))
        self.assertEqual((cases["pair.clean"]["clean"], cases["pair.clean"]["clean_of"]), (None, "pair"))
        companion, coupled = self.copy("s1", cases["pair.clean"]), self.copy("s1", cases["pair"])
        self.assertFalse(companion.HasField("particles"))
        self.assertTrue(study.has_particles(coupled))
        coupled.ClearField("particles")
        self.assertEqual(scene_proto.scene_text(companion), scene_proto.scene_text(coupled))
        self.assertEqual(self.summary("s1", "pair.clean")["particles"], "0")

        # v/v0 in the index: the final mean velocities' ratio.
        self.assertEqual(cases["chan"]["result"]["v_over_v0"], 1.0)
        u = self.summary("s1", "pair")["mean_velocity_x"]
        u0 = self.summary("s1", "pair.clean")["mean_velocity_x"]
        self.assertEqual(cases["pair"]["result"]["mean_velocity_x"], u)
        self.assertEqual(cases["pair"]["result"]["v_over_v0"], u / u0)
        self.assertLess(cases["pair"]["result"]["v_over_v0"], 1.0)  # the spheres slow the flow
        self.assertGreater(cases["pair"]["result"]["v_over_v0"], 0.5)
        self.assertEqual(cases["pair"]["result"]["agglomerate_count"], 0)

        # v/v0 over time: exactly 1 for the clean case paired with itself, the step-by-step
        # ratio of the two series for the coupled case.
        s1 = os.path.join(self.tmp, "s1")
        t, ratio = study.v_over_v0(s1, "chan")
        header, rows = read_csv(os.path.join(s1, "chan", "series.csv"))
        self.assertEqual(len(t), 20)
        self.assertEqual(list(t), [float(r[header.index("time")]) for r in rows])
        self.assertTrue(all(x == 1.0 for x in ratio), ratio)
        t, ratio = study.v_over_v0(s1, "pair")
        header, rows = read_csv(os.path.join(s1, "pair", "series.csv"))
        _, rows0 = read_csv(os.path.join(s1, "pair.clean", "series.csv"))
        ux = header.index("mean_ux")
        self.assertEqual([r[0] for r in rows], [r[0] for r in rows0])
        self.assertEqual(list(ratio), [float(a[ux]) / float(b[ux]) for a, b in zip(rows, rows0)])
        # series.csv has 10 significant digits, summary.json all 17.
        self.assertAlmostEqual(ratio[-1], cases["pair"]["result"]["v_over_v0"], delta=1e-9)
        r = self.run_study("vv0", "s1", "pair")
        self.assertEqual(r.returncode, 0, r.stderr)
        lines = r.stdout.splitlines()
        self.assertEqual(lines[0], "step,time,v_over_v0")
        self.assertEqual([float(x.split(",")[2]) for x in lines[1:]], list(ratio))
        r = self.run_study("vv0", "s1", "pair.clean")
        self.assertEqual(r.returncode, 2)
        self.assertIn("no clean companion", r.stderr)

        r = self.run_study("status", "s1")
        self.assertEqual(r.returncode, 0, r.stderr)
        for name in cases:
            self.assertRegex(r.stdout, r"(?m)^%s +done +200 " % name.replace(".", r"\."))
        self.assertRegex(r.stdout, r"(?m)^chan .*v/v0 1$")
        self.assertRegex(r.stdout, r"(?m)^pair .*v/v0 0\.9")

        # The same command again: every case is done and unchanged, nothing runs or is rewritten.
        before = files_and_mtimes(s1)
        del before["study.json"]
        r = self.run_study("run", "--out", "s1", "--clean", "--jobs", "2", "chan.pbtxt", "pair.pbtxt")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("3 of 3 cases already done (skipped)", r.stderr)
        self.assertNotIn("starting", r.stderr)
        after = files_and_mtimes(s1)
        self.assertEqual({k: after[k] for k in before}, before)
        self.assertEqual([c["status"] for c in self.index("s1")["cases"]], ["done"] * 3)

    def test_interrupted_case_resumes_from_its_checkpoint(self):
        log = os.path.join(self.tmp, "s2", "logs", "long.log")
        args = [sys.executable, STUDY, "run", "--out", "s2", "--build", self.build, "--progress", "0.5", "long.pbtxt"]
        runner = subprocess.Popen(args, cwd=self.tmp, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # Interrupt the runner once the case has written a checkpoint (default: every 5 %).
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and runner.poll() is None:
            if os.path.exists(log) and "checkpoint at step" in read_text(log):
                break
            time.sleep(0.02)
        self.assertIsNone(runner.poll(), "the case ended before it could be interrupted")
        runner.send_signal(signal.SIGINT)
        _, err = runner.communicate(timeout=60)
        self.assertEqual(runner.returncode, 130, err)
        self.assertIn("SIGINT: stopping", err)
        (case,) = self.index("s2")["cases"]
        self.assertEqual((case["status"], case["exit_code"], case["steps"]), ("interrupted", 130, LONG_STEPS))
        summary = self.summary("s2", "long")
        self.assertEqual(summary["status"], "interrupted")
        self.assertIn("interrupted by signal Interrupt", summary["message"])
        self.assertLess(int(summary["steps"]), LONG_STEPS)
        self.assertTrue(os.path.exists(os.path.join(self.tmp, "s2", "long", "checkpoint.pb")))
        self.assertIn("--checkpoint-every %d" % (LONG_STEPS // 20), read_text(log))

        # `resume` reruns the recorded command: the case continues from its checkpoint.
        r = self.run_study("resume", "s2")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("resuming long", r.stderr)
        text = read_text(log)
        self.assertIn("interrupted by signal Interrupt", text)  # the log keeps the first part
        resumed = [int(line.split()[4]) for line in text.splitlines() if "resumed at step" in line]
        self.assertEqual(len(resumed), 1, text)
        self.assertTrue(0 < resumed[0] < LONG_STEPS, resumed)
        (case,) = self.index("s2")["cases"]
        self.assertEqual((case["status"], case["exit_code"]), ("done", 0))
        self.assertEqual(self.summary("s2", "long")["steps"], str(LONG_STEPS))

        # An uninterrupted run of the same case: the same rows, column by column (all but the
        # two timing columns, which no two runs share).
        r = self.run_study("run", "--out", "s3", "long.pbtxt")
        self.assertEqual(r.returncode, 0, r.stderr)
        header, rows = read_csv(os.path.join(self.tmp, "s2", "long", "series.csv"))
        header_ref, rows_ref = read_csv(os.path.join(self.tmp, "s3", "long", "series.csv"))
        self.assertEqual(header, header_ref)
        self.assertTrue(TIMING_COLUMNS <= set(header))
        keep = [k for k, name in enumerate(header) if name not in TIMING_COLUMNS]
        self.assertEqual(len(rows), LONG_STEPS // 500)
        self.assertEqual([[r[k] for k in keep] for r in rows], [[r[k] for k in keep] for r in rows_ref])

    def test_sweep_runs_the_product_with_the_fields_set(self):
        r = self.run_study("run", "--out", "s4", "--jobs", "2", "--steps", "20",
                           "--sweep", "fluid.pressure_gradient.x=1e6,2e6", "--sweep", "fluid.precision=DOUBLE,float",
                           "chand.pbtxt")
        self.assertEqual(r.returncode, 0, r.stderr)
        cases = {c["name"]: c for c in self.index("s4")["cases"]}
        expected = {}
        for g_text, g in (("1e6", 1e6), ("2e6", 2e6)):
            for p_text, p in (("DOUBLE", "DOUBLE"), ("float", "FLOAT")):
                expected["chand-fluid.pressure_gradient.x=%s-fluid.precision=%s" % (g_text, p_text)] = (g, p)
        self.assertEqual(set(cases), set(expected))
        velocity = {}
        for name, (g, p) in expected.items():
            c = cases[name]
            self.assertEqual((c["status"], c["steps"], c["clean"]), ("done", 20, None), c)
            self.assertEqual(c["sweep"], {"fluid.pressure_gradient.x": g, "fluid.precision": p})
            scene = self.copy("s4", c)
            self.assertEqual(scene.fluid.pressure_gradient.x, g)
            self.assertEqual(scene.fluid.precision, scene_proto.module().Fluid.Precision.Value(p))
            self.assertEqual(scene.time.WhichOneof("length"), "steps")  # --steps replaced the duration
            self.assertEqual(scene.time.steps, 20)
            self.assertEqual(self.summary("s4", name)["steps"], "20")
            velocity[(g, p)] = self.summary("s4", name)["mean_velocity_x"]
        # The runs saw the swept gradient: Stokes flow, twice the gradient gives twice the speed.
        for p in ("DOUBLE", "FLOAT"):
            self.assertAlmostEqual(velocity[(2e6, p)] / velocity[(1e6, p)], 2.0, delta=1e-3)

    def test_bad_sweep_exits_2_naming_the_field(self):
        for sweep, words in (("fluid.no_such_field=1,2", ["fluid.no_such_field", "Fluid has:", "tau"]),
                             ("fluid.tau=0.6,abc", ["fluid.tau", "'abc' is not a number"]),
                             ("fluid.precision=QUAD", ["fluid.precision", "DOUBLE, FLOAT"]),
                             ("fluid.pressure_gradient=1", ["fluid.pressure_gradient is a message"]),
                             ("bogus.x=1", ["bogus", "Scene has:"])):
            r = self.run_study("run", "--out", "bad", "--sweep", sweep, "chan.pbtxt")
            self.assertEqual(r.returncode, 2, (sweep, r.stderr))
            for w in words:
                self.assertIn(w, r.stderr, sweep)
            self.assertFalse(os.path.exists(os.path.join(self.tmp, "bad")), "nothing is written for bad input")
        # A scene that coordinator check refuses stops the study before anything runs.
        r = self.run_study("run", "--out", "bad", "--sweep", "fluid.tau=0.65,0.4", "chan.pbtxt")
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("fluid.tau: must be > 1/2", r.stderr)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, "bad")))


class StudyCasesTest(unittest.TestCase):
    """The scene fields and the cases of a study, without running the coordinator."""

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="lbmdem-study-test-")
        for name, text in (("pair.pbtxt", PAIR), ("long.pbtxt", LONG)):
            with open(os.path.join(self.tmp, name), "w") as f:
                f.write(text)

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def test_fields_cases_and_paths_without_running(self):
        scene = scene_proto.parse_scene(PAIR)
        self.assertEqual(study.set_field(scene, "domain.periodic_y", "true"), True)
        self.assertTrue(scene.domain.periodic_y)
        self.assertEqual(study.set_field(scene, "time.steps", "1e3"), 1000)
        self.assertEqual(scene.time.steps, 1000)
        self.assertEqual(study.set_field(scene, "particles.contact_model", "jkr"), "JKR")
        self.assertEqual(scene.particles.contact_model, scene_proto.module().Particles.ContactModel.Value("JKR"))
        study.set_field(scene, "particles.particle[1].radius", "2e-6")
        self.assertEqual((scene.particles.particle[0].radius, scene.particles.particle[1].radius), (2.5e-6, 2e-6))
        study.set_field(scene, "fluid.dt", "1e-7")  # a oneof: replaces tau
        self.assertEqual(scene.fluid.WhichOneof("time_step"), "dt")
        for path, value, words in (("particles.particle.radius", "1", "is a list"),
                                   ("particles.particle[5].radius", "1", "has 2 elements"),
                                   ("time.steps", "1.5", "not an integer"),
                                   ("domain.periodic_x", "maybe", "not a bool"),
                                   ("domain.size.w", "1", "domain.size.w")):
            with self.assertRaises(study.StudyError) as e:
                study.set_field(scene, path, value)
            self.assertIn(words, str(e.exception))

        # Build the cases of a study (no run): STL paths made absolute, thread counts, a shared
        # clean companion for sweeps of particle fields only.
        sub = os.path.join(self.tmp, "sub")
        os.makedirs(sub, exist_ok=True)
        with open(os.path.join(sub, "stl.pbtxt"), "w") as f:
            f.write(PAIR + 'geometry { surface { stl { path: "walls/floor.stl" } } '
                           'surface { stl { path: "/abs/roof.stl" } } }\n')
        args = study.make_parser().parse_args(
            ["run", "--out", "x", "--clean", "--jobs", "2", "--sweep", "particles.particle[0].density=1100,1300",
             os.path.join(sub, "stl.pbtxt")])
        cases = study.build_cases(args)
        names = ["stl-particles.particle.0.density=1100", "stl.clean", "stl-particles.particle.0.density=1300"]
        self.assertEqual([c.name for c in cases], names)
        self.assertEqual([c.clean for c in cases], ["stl.clean", None, "stl.clean"])
        self.assertEqual([c.clean_of for c in cases], [None, names[0], None])
        self.assertFalse(cases[1].scene.HasField("particles"))
        self.assertEqual([c.sweep for c in cases], [{"particles.particle[0].density": 1100.0}, {},
                                                    {"particles.particle[0].density": 1300.0}])
        self.assertEqual([c.scene.particles.particle[0].density for c in (cases[0], cases[2])], [1100, 1300])
        for c in cases:
            paths = [s.stl.path for s in c.scene.geometry.surface]
            self.assertEqual(paths, [os.path.join(sub, "walls", "floor.stl"), "/abs/roof.stl"])
            self.assertEqual(c.scene.fluid.threads, max(1, study.cpu_count() // 2))
        # A scene's own thread count stays; a fluid-only case is its own clean flow.
        args = study.make_parser().parse_args(["run", "--out", "x", "--clean", "--jobs", "2",
                                               os.path.join(self.tmp, "long.pbtxt")])
        (case,) = study.build_cases(args)
        self.assertEqual((case.name, case.clean, case.scene.fluid.threads), ("long", "long", 1))
        # Two scenes with one stem would share a directory: refused.
        args = study.make_parser().parse_args(["run", "--out", "x", os.path.join(self.tmp, "pair.pbtxt"),
                                               os.path.join(sub, "..", "pair.pbtxt")])
        with self.assertRaises(study.StudyError) as e:
            study.build_cases(args)
        self.assertIn("two cases named pair", str(e.exception))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--build", metavar="DIR", help="build directory with the coordinator")
    known, rest = ap.parse_known_args()
    if known.build:
        BUILD = os.path.abspath(known.build)
    unittest.main(argv=[sys.argv[0]] + rest)
