#!/usr/bin/python3
"""Study runner: run a set of scenes (and parameter sweeps of them) as the cases of one study.

    tools/study.py run --out STUDY_DIR [options] SCENE...   run (or continue) a study
    tools/study.py resume STUDY_DIR                          rerun what STUDY_DIR/study.json recorded
    tools/study.py status STUDY_DIR                          the cases as a table
    tools/study.py vv0 STUDY_DIR CASE                        v/v0 of a case against its clean flow

Each case is one `coordinator run` into STUDY_DIR/<case>/ from a copy of its scene written to
STUDY_DIR/scenes/<case>.pbtxt; the coordinator's output goes to STUDY_DIR/logs/<case>.log and the
state of every case to STUDY_DIR/study.json (docs/study-runner.md). Other tools can import this
file (`sys.path.insert(0, "tools"); import study`) for `v_over_v0(study_dir, case)` and
`load_index(study_dir)`.

Needs Debian's python3-protobuf (tools/scene_proto.py) and numpy (v_over_v0).
"""
import argparse
import csv
import ctypes
import datetime
import fcntl
import itertools
import json
import math
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scene_proto  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
INDEX = "study.json"
LOCK = ".study.lock"
RESERVED = {"scenes", "logs"}  # directories of the study itself; no case may be named so
# Coordinator exit codes (README.md "Exit codes") and the case status each one leaves.
EXIT_DONE, EXIT_BAD_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 0, 2, 4, 130
OUTPUTS = ("summary.json", "series.csv", "agglomerates.csv", "run.h5", "run.xdmf", "checkpoint.pb")

PROGRESS_RE = re.compile(r"^step (\d+)/(\d+)\s")
RESUMED_RE = re.compile(r"resumed at step (\d+) of (\d+)")
CHECK_STEPS_RE = re.compile(r"\bsteps = (\d+)")
CHECK_CELLS_RE = re.compile(r"= (\d+) cells")


class StudyError(Exception):
    """Bad input (exit 2): the message says what and where."""


# ---------------------------------------------------------------------------------------------
# Small helpers


def now_iso():
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def hms(seconds):
    if seconds is None or not math.isfinite(seconds):
        return "--:--:--"
    seconds = int(round(seconds))
    return "%d:%02d:%02d" % (seconds // 3600, seconds // 60 % 60, seconds % 60)


def cpu_count():
    """Cores this process may use (its affinity mask where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def write_atomic(path, text):
    """Write text to path through a temporary file in the same directory and os.replace."""
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path) or ".", prefix="." + os.path.basename(path) + ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def sanitise(text):
    """A file-name-safe form of text: list indices [i] become .i, anything else but letters,
    digits and ._,=+- becomes '_'."""
    return re.sub(r"[^A-Za-z0-9._,=+-]", "_", re.sub(r"\[(\d+)\]", r".\1", text))


def find_coordinator(build):
    """The coordinator binary: --build DIR, else $LBMDEM_BUILD, else build-release/ or build/."""
    if build is None:
        build = os.environ.get("LBMDEM_BUILD") or None
    if build is not None:
        path = os.path.abspath(os.path.join(build, "coordinator"))
        if not os.access(path, os.X_OK):
            raise StudyError("no coordinator in build directory %s (build the project: scripts/setup.sh)" % build)
        return path
    for d in ("build-release", "build"):
        path = os.path.join(ROOT, d, "coordinator")
        if os.access(path, os.X_OK):
            return path
    raise StudyError("no coordinator in %s/build-release or %s/build: build the project (scripts/setup.sh) "
                     "or name the build directory with --build DIR or LBMDEM_BUILD" % (ROOT, ROOT))


# ---------------------------------------------------------------------------------------------
# Scene fields by dotted path, through the protobuf descriptors

_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _convert(field, text, path):
    """text converted to the type of the scalar field (a FieldDescriptor); StudyError if it cannot."""
    fd = field
    t = fd.type
    if t in (fd.TYPE_DOUBLE, fd.TYPE_FLOAT):
        try:
            return float(text)
        except ValueError:
            raise StudyError("--sweep %s: %r is not a number" % (path, text)) from None
    if t in (fd.TYPE_INT32, fd.TYPE_INT64, fd.TYPE_UINT32, fd.TYPE_UINT64, fd.TYPE_SINT32, fd.TYPE_SINT64,
             fd.TYPE_FIXED32, fd.TYPE_FIXED64, fd.TYPE_SFIXED32, fd.TYPE_SFIXED64):
        try:
            return int(text)
        except ValueError:
            pass
        try:
            value = float(text)  # "1e4" for a step count
        except ValueError:
            value = math.nan
        if math.isfinite(value) and value == int(value):
            return int(value)
        raise StudyError("--sweep %s: %r is not an integer" % (path, text))
    if t == fd.TYPE_BOOL:
        low = text.strip().lower()
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise StudyError("--sweep %s: %r is not a bool (true or false)" % (path, text))
    if t == fd.TYPE_ENUM:
        names = [v.name for v in fd.enum_type.values]
        for name in names:
            if name.lower() == text.strip().lower():
                return name
        raise StudyError("--sweep %s: %r is not one of %s" % (path, text, ", ".join(names)))
    if t == fd.TYPE_STRING:
        return text
    raise StudyError("--sweep %s: fields of this type cannot be swept" % path)


def _split_path(path):
    """[(name, index or None, the path up to here), ...] of a dotted field path."""
    parts, done = [], []
    for part in path.split("."):
        m = _PATH_PART.match(part)
        done.append(part)
        if not m:
            raise StudyError("--sweep %s: %r is not a field name (a name, or name[index] for a list)"
                             % (path, part))
        parts.append((m.group(1), int(m.group(2)) if m.group(2) is not None else None, ".".join(done)))
    return parts


def field_descriptor(path):
    """The descriptor of the scalar field that a dotted path such as "fluid.pressure_gradient.x" or
    "geometry.surface[0].channel.open_angle" names in the Scene schema; StudyError naming the path
    (and the fields that exist there) if it names none."""
    descriptor = scene_proto.module().Scene.DESCRIPTOR
    parts = _split_path(path)
    for k, (name, index, here) in enumerate(parts):
        fd = descriptor.fields_by_name.get(name)
        if fd is None:
            raise StudyError("--sweep %s: the scene has no field %s (%s has: %s)"
                             % (path, here, descriptor.name, ", ".join(sorted(descriptor.fields_by_name))))
        repeated = fd.label == fd.LABEL_REPEATED
        if repeated and index is None:
            raise StudyError("--sweep %s: %s is a list; name one element, e.g. %s[0]" % (path, here, here))
        if not repeated and index is not None:
            raise StudyError("--sweep %s: %s is not a list" % (path, here))
        last = k == len(parts) - 1
        if fd.type == fd.TYPE_MESSAGE:
            if last:
                raise StudyError("--sweep %s: %s is a message; name one of its fields (%s)"
                                 % (path, here, ", ".join(sorted(fd.message_type.fields_by_name))))
            descriptor = fd.message_type
        elif not last:
            raise StudyError("--sweep %s: %s is a value, not a message" % (path, here))
    return fd


def check_field(path, texts):
    """texts converted to the type of the field path (StudyError if there is no such field or a
    value does not fit it)."""
    fd = field_descriptor(path)
    return [_convert(fd, t, path) for t in texts]


def resolve_field(scene, path):
    """(message, field descriptor, index or None) of the field path in scene, creating the
    sub-messages on the way; StudyError naming the path if it does not exist there."""
    fd = field_descriptor(path)
    msg = scene
    parts = _split_path(path)
    for name, index, here in parts[:-1]:
        value = getattr(msg, name)
        if index is not None:
            if index >= len(value):
                raise StudyError("--sweep %s: %s has %d elements in this scene" % (path, here, len(value)))
            value = value[index]
        msg = value
    name, index, here = parts[-1]
    if index is not None and index >= len(getattr(msg, name)):
        raise StudyError("--sweep %s: %s has %d elements in this scene" % (path, here, len(getattr(msg, name))))
    return msg, fd, index


def set_field(scene, path, text):
    """Set the field path of scene to text converted to the field's type; returns the value."""
    msg, fd, index = resolve_field(scene, path)
    value = _convert(fd, text, path)
    stored = fd.enum_type.values_by_name[value].number if fd.type == fd.TYPE_ENUM else value
    try:
        if index is None:
            setattr(msg, fd.name, stored)
        else:
            getattr(msg, fd.name)[index] = stored
    except (ValueError, TypeError) as e:
        raise StudyError("--sweep %s: %s" % (path, e)) from None
    return value


def has_particles(scene):
    """True when the scene has particles (a particles block with a particle or a fill)."""
    return scene.HasField("particles") and (len(scene.particles.particle) > 0 or len(scene.particles.fill) > 0)


def absolute_stl_paths(scene, scene_dir):
    """Make the scene's STL paths absolute (they are relative to the directory of the scene)."""
    for surface in scene.geometry.surface:
        if surface.WhichOneof("shape") == "stl" and not os.path.isabs(surface.stl.path):
            surface.stl.path = os.path.normpath(os.path.join(scene_dir, surface.stl.path))


def normalised(scene_text):
    """A scene text in a canonical form that ignores comments, layout and fluid.threads (which
    the runner sets from --jobs and which a checkpoint's run keeps): for "is the copy unchanged"."""
    scene = scene_proto.parse_scene(scene_text)
    if scene.HasField("fluid"):
        scene.fluid.threads = 0
    return scene_proto.scene_text(scene)


# ---------------------------------------------------------------------------------------------
# The cases of a study


class Case:
    """One coordinator run of a study (and, while it runs, its child process)."""

    def __init__(self, name, scene_path, scene, sweep, clean=None, clean_of=None):
        self.name = name
        self.scene_path = scene_path   # the original scene, as given
        self.scene = scene             # the message written to the copy
        self.sweep = sweep             # {field: value}
        self.clean = clean
        self.clean_of = clean_of
        self.text = None               # the copy's text
        self.steps = None              # total coupling steps
        self.cells = 0                 # fluid cells (0: DEM-only)
        self.status = "pending"
        self.exit_code = None
        self.wall_seconds = None
        self.started = None
        self.finished = None
        self.result = None             # numbers from summary.json (without v_over_v0)
        self.action = "run"            # "skip" (done), "resume" (checkpoint), "run" (from the start)
        self.fallback_done = False     # a refused resume already fell back to a fresh run
        # While running:
        self.proc = None
        self.log = None
        self.log_offset = 0
        self.log_partial = ""
        self.t0 = None
        self.step = 0                  # latest step known
        self.first_point = None        # (time, step) of the first progress of this attempt
        self.last_point = None
        self.sec_per_step = None       # measured: this attempt, or an earlier run's summary
        self.forwarded = 0             # signals passed on to this attempt

    @property
    def copy_rel(self):
        return os.path.join("scenes", self.name + ".pbtxt")

    @property
    def log_rel(self):
        return os.path.join("logs", self.name + ".log")

    def record(self, results):
        result = dict(self.result) if self.result is not None else None
        if result is not None and self.clean is not None:
            clean = results.get(self.clean)
            u, u0 = result.get("mean_velocity_x"), (clean or {}).get("mean_velocity_x")
            if u is not None and u0:
                result["v_over_v0"] = u / u0
        return {
            "name": self.name, "scene": self.scene_path, "scene_copy": self.copy_rel, "out": self.name,
            "log": self.log_rel, "clean": self.clean, "clean_of": self.clean_of, "sweep": self.sweep,
            "steps": self.steps, "cells": self.cells, "status": self.status, "exit_code": self.exit_code,
            "wall_seconds": self.wall_seconds, "started": self.started, "finished": self.finished,
            "result": result,
        }


def parse_sweeps(options):
    """[(field, [(text, value), ...]), ...] from the --sweep FIELD=V1,V2 options."""
    sweeps, seen = [], set()
    for option in options or []:
        field, sep, values = option.partition("=")
        field = field.strip()
        texts = [v.strip() for v in values.split(",")]
        if not sep or not field or not all(texts):
            raise StudyError("--sweep %r: expected FIELD=V1,V2,... (e.g. fluid.pressure_gradient.x=1e6,2e6)" % option)
        if field in seen:
            raise StudyError("--sweep %s given twice: list all its values in one option" % field)
        seen.add(field)
        sweeps.append((field, list(zip(texts, check_field(field, texts)))))
    return sweeps


def summary_result(summary):
    """The few numbers of a run's summary.json that the index keeps."""
    if not summary:
        return None
    keys = ("mean_velocity_x", "mean_velocity_y", "mean_velocity_z", "simulated_time", "mlups",
            "agglomerate_count", "single_particles", "duct_l2_error", "max_mach")
    result = {k: summary[k] for k in keys if k in summary}
    aggl = summary.get("agglomerates") or []
    if aggl:
        result["largest_agglomerate"] = int(aggl[0].get("size", 0))
    for k in ("agglomerate_count", "single_particles"):
        if k in result:
            result[k] = int(result[k])  # int64: a JSON string
    return result


def build_cases(args):
    """The study's cases in run order: each scene times the product of the sweeps, each case with
    particles followed (with --clean) by its clean companion."""
    sweeps = parse_sweeps(args.sweep)
    if args.steps is not None and any(f == "time.steps" for f, _ in sweeps):
        raise StudyError("--steps and --sweep time.steps both set the run length: give one")
    jobs_threads = max(1, cpu_count() // args.jobs) if args.jobs > 1 else None
    cases, names = [], {}

    def add(case):
        if case.name in RESERVED:
            raise StudyError("case name %r is reserved for the study's own directory: rename the scene" % case.name)
        if case.name in names:
            if names[case.name].scene_path != case.scene_path or case.clean_of is None:
                raise StudyError("two cases named %s (from %s and %s): rename one scene"
                                 % (case.name, names[case.name].scene_path, case.scene_path))
            return names[case.name]  # a clean companion that another case already has
        names[case.name] = case
        cases.append(case)
        return case

    for scene_path in args.scenes:
        try:
            base = scene_proto.load_scene(scene_path)
        except OSError as e:
            raise StudyError("cannot read scene %s: %s" % (scene_path, e.strerror)) from None
        except Exception as e:  # text_format.ParseError and decode errors
            raise StudyError("scene %s: %s" % (scene_path, e)) from None
        absolute_stl_paths(base, os.path.dirname(os.path.abspath(scene_path)))
        stem = os.path.splitext(os.path.basename(scene_path))[0]
        for combo in itertools.product(*[[(field, t, v) for t, v in values] for field, values in sweeps]):
            scene = type(base)()
            scene.CopyFrom(base)
            for field, text, _ in combo:
                try:
                    set_field(scene, field, text)
                except StudyError as e:
                    raise StudyError("%s (scene %s)" % (e, scene_path)) from None
            if args.steps is not None:
                scene.time.steps = args.steps  # a oneof with duration: clears it
            if jobs_threads and scene.HasField("fluid") and scene.fluid.threads == 0:
                scene.fluid.threads = jobs_threads
            name = sanitise(stem + "".join("-%s=%s" % (f, t) for f, t, _ in combo))
            case = add(Case(name, scene_path, scene, {f: v for f, _, v in combo}))
            if not args.clean:
                continue
            if not has_particles(scene):
                case.clean = case.name  # a flow without particles is its own clean flow: v/v0 = 1
                continue
            if not scene.HasField("fluid"):
                continue  # DEM only: no flow to compare with
            clean = type(scene)()
            clean.CopyFrom(scene)
            clean.ClearField("particles")
            # Sweeps of particle fields leave the clean flow alike: one companion for all of them.
            kept = [(f, t) for f, t, _ in combo if not f.startswith("particles.")]
            clean_name = sanitise(stem + "".join("-%s=%s" % (f, t) for f, t in kept)) + ".clean"
            companion = add(Case(clean_name, scene_path, clean, {f: v for f, t, v in combo if (f, t) in kept},
                                 clean_of=case.name))
            case.clean = companion.name
    for case in cases:
        header = "# Written by tools/study.py: case %s from %s%s (STL paths made absolute).\n" % (
            case.name, os.path.abspath(case.scene_path),
            "".join(", %s = %s" % (f, v) for f, v in case.sweep.items()))
        case.text = header + scene_proto.scene_text(case.scene)
    return cases


# ---------------------------------------------------------------------------------------------
# Planning: what each case needs (skip, resume, run), checked with `coordinator check`


def plan(cases, study_dir, coordinator, previous):
    """Decide each case's action from its directory; check the scenes to be run (StudyError
    listing every refused scene); fill in steps and cells. previous: the earlier index's records
    by name (times of done and resumed cases carry over)."""
    to_check = []
    for case in cases:
        prev = previous.get(case.name) or {}
        out = os.path.join(study_dir, case.name)
        copy = os.path.join(study_dir, case.copy_rel)
        try:
            with open(copy, encoding="utf-8") as f:
                unchanged = normalised(f.read()) == normalised(case.text)
        except Exception:
            unchanged = False
        summary = read_json(os.path.join(out, "summary.json")) if unchanged else None
        if summary and summary.get("status") == "done":
            case.action, case.status, case.exit_code = "skip", "done", 0
            case.steps = int(summary.get("steps", 0))
            case.cells = int(summary.get("fluid_cells", 0))
            case.step = case.steps
            case.result = summary_result(summary)
            wall = summary.get("wall_seconds")
            if wall and case.steps:
                case.sec_per_step = wall / case.steps
            if prev.get("status") == "done":
                case.wall_seconds, case.started, case.finished = (prev.get(k) for k in ("wall_seconds", "started",
                                                                                         "finished"))
            else:
                case.wall_seconds = wall
            continue
        case.action = "resume" if unchanged and os.path.exists(os.path.join(out, "checkpoint.pb")) else "run"
        if case.action == "resume":
            case.wall_seconds, case.started = prev.get("wall_seconds"), prev.get("started")
        to_check.append(case)

    errors = []
    batch = max(2, cpu_count())
    with tempfile.TemporaryDirectory(prefix="study-check-") as tmpdir:  # nothing in the study yet
        for first in range(0, len(to_check), batch):
            running = []
            for case in to_check[first:first + batch]:
                tmp = os.path.join(tmpdir, case.name + ".pbtxt")
                with open(tmp, "w", encoding="utf-8") as f:
                    f.write(case.text)
                proc = subprocess.Popen([coordinator, "check", tmp], stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
                running.append((case, proc))
            for case, proc in running:
                errors += _checked(case, *proc.communicate(), proc.returncode)
    if errors:
        raise StudyError("\n".join(errors))


def _checked(case, out, err, returncode):
    """Steps and cells of a case from its `coordinator check` output; [the error] if refused."""
    steps = CHECK_STEPS_RE.search(out)
    if returncode != 0 or not steps:
        return ["case %s (%s): coordinator check refused its scene (exit %d):\n%s"
                % (case.name, case.scene_path, returncode, (err or out).strip())]
    case.steps = int(steps.group(1))
    cells = CHECK_CELLS_RE.search(out)
    case.cells = int(cells.group(1)) if cells else 0
    return []


# ---------------------------------------------------------------------------------------------
# Running


def _child_setup(parent_pid, libc):
    """In the child before exec: its own process group (a Ctrl-C on the terminal reaches only the
    runner, which forwards it once), and SIGTERM when the runner dies (even by kill -9), so no
    case runs on unobserved; the coordinator then writes its output and ends its servers."""
    if libc is not None:
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the runner died before the prctl
        os._exit(EXIT_INTERRUPTED)


class Runner:
    def __init__(self, study_dir, cases, coordinator, args, command, cwd):
        self.dir = study_dir
        self.cases = cases
        self.coordinator = coordinator
        self.args = args
        self.command = command
        self.cwd = cwd
        self.tty = sys.stderr.isatty()
        self.signal = None       # the first signal received
        self.signals = 0         # signals received
        self.t_start = time.monotonic()
        self.status_line = False  # a rewritten status line is on the terminal
        try:
            self.libc = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None
        except OSError:
            self.libc = None

    # -- the index

    def write_index(self):
        results = {c.name: c.result for c in self.cases if c.status == "done" and c.result is not None}
        index = {
            "study": os.path.basename(os.path.normpath(self.dir)),
            "command": self.command,
            "cwd": self.cwd,
            "coordinator": self.coordinator,
            "runner_pid": os.getpid(),
            "updated": now_iso(),
            "cases": [c.record(results) for c in self.cases],
        }
        write_atomic(os.path.join(self.dir, INDEX), json.dumps(index, indent=1) + "\n")

    # -- messages

    def say(self, text):
        """An event line (on a terminal above the rewritten status line)."""
        if self.tty and self.status_line:
            sys.stderr.write("\r\x1b[K")
            self.status_line = False
        sys.stderr.write("study: %s\n" % text)
        sys.stderr.flush()

    def progress_text(self):
        count = {}
        for c in self.cases:
            count[c.status] = count.get(c.status, 0) + 1
        total = sum(c.steps or 0 for c in self.cases)
        steps = sum(min(c.step, c.steps or 0) for c in self.cases)
        eta = self.eta()
        parts = ["%d/%d done" % (count.get("done", 0), len(self.cases)),
                 "%d running" % count.get("running", 0), "%d pending" % count.get("pending", 0)]
        parts += ["%d %s" % (count[s], s) for s in ("interrupted", "failed", "unstable") if count.get(s)]
        return "%s | steps %d/%d (%.1f %%) | elapsed %s | ETA %s" % (
            ", ".join(parts), steps, total, 100.0 * steps / total if total else 100.0,
            hms(time.monotonic() - self.t_start), hms(eta))

    def show_progress(self):
        line = "study: " + self.progress_text()
        if self.tty:
            try:
                columns = os.get_terminal_size(2).columns
            except OSError:
                columns = 0
            if columns > 20:  # one line, or the rewriting would leave the wrapped part behind
                line = line[:columns - 1]
            sys.stderr.write("\r" + line + "\x1b[K")
            self.status_line = True
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def eta(self):
        """Seconds left: sum over unfinished cases of remaining steps x seconds per step, over the
        slots in use. A case's seconds per step is its own measured rate when it has one, else the
        measured cases' seconds per cell-step times its cells (DEM-only cases: their mean rate)."""
        measured = [c for c in self.cases if c.sec_per_step]
        fluid = [c for c in measured if c.cells > 0]
        per_cell = sum(c.sec_per_step for c in fluid) / sum(c.cells for c in fluid) if fluid else None
        dem = [c.sec_per_step for c in measured if c.cells == 0]
        mean_sps = sum(c.sec_per_step for c in measured) / len(measured) if measured else None
        left, unfinished = 0.0, 0
        for c in self.cases:
            if c.status in ("done", "failed", "unstable") or c.steps is None:
                continue
            unfinished += 1
            remaining = max(0, c.steps - c.step)
            sps = c.sec_per_step
            if sps is None:
                if c.cells > 0 and per_cell is not None:
                    sps = per_cell * c.cells
                elif c.cells == 0 and dem:
                    sps = sum(dem) / len(dem)
                else:
                    sps = mean_sps
            if sps is None:
                return None
            left += remaining * sps
        return left / max(1, min(self.args.jobs, unfinished)) if unfinished else 0.0

    # -- children

    def start(self, case):
        out = os.path.join(self.dir, case.name)
        log_path = os.path.join(self.dir, case.log_rel)
        os.makedirs(out, exist_ok=True)
        if case.action == "resume":
            cmd = [self.coordinator, "resume", out]
            log = open(log_path, "a", encoding="utf-8")
        else:
            for name in OUTPUTS:  # a fresh start: nothing of an earlier run may be mistaken for this one's
                path = os.path.join(out, name)
                if os.path.exists(path):
                    os.unlink(path)
            write_atomic(os.path.join(self.dir, case.copy_rel), case.text)
            every = self.args.checkpoint_every
            if every is None:
                every = max(1, (case.steps or 0) // 20)  # about every 5 % of the run
            cmd = [self.coordinator, "run", os.path.join(self.dir, case.copy_rel), "--out", out]
            if every > 0:
                cmd += ["--checkpoint-every", str(every)]
            # A new log, unless this start follows a refused resume (whose lines stay above).
            log = open(log_path, "a" if case.fallback_done else "w", encoding="utf-8")
            case.wall_seconds = None
        log.write("study.py %s: %s\n" % (now_iso(), " ".join(shlex.quote(a) for a in cmd)))
        log.flush()
        case.log_offset = log.tell()
        case.log_partial = ""
        parent = os.getpid()
        case.t0 = time.monotonic()
        try:
            case.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                         process_group=0, preexec_fn=lambda: _child_setup(parent, self.libc))
        except OSError as e:
            log.write("study.py: cannot start the coordinator: %s\n" % e)
            log.close()
            case.status, case.exit_code, case.finished = "failed", EXIT_BAD_INPUT, now_iso()
            self.say("%s failed: cannot start %s: %s" % (case.name, self.coordinator, e.strerror))
            self.write_index()
            return
        case.log = log
        case.step = 0
        case.first_point = case.last_point = None
        case.forwarded = 0
        if case.action != "resume" or not case.started:
            case.started = now_iso()
        case.status, case.exit_code, case.finished = "running", None, None
        self.say("%s %s (%s steps)" % ("resuming" if case.action == "resume" else "starting", case.name, case.steps))
        self.write_index()

    def read_progress(self, case):
        """Follow the case's log: the latest step of the coordinator's progress lines."""
        path = os.path.join(self.dir, case.log_rel)
        try:
            with open(path, "rb") as f:
                f.seek(case.log_offset)
                chunk = f.read()
        except OSError:
            return
        case.log_offset += len(chunk)
        lines = (case.log_partial + chunk.decode("utf-8", "replace")).split("\n")
        case.log_partial = lines.pop()
        t = time.monotonic()
        for line in lines:
            m = PROGRESS_RE.match(line) or RESUMED_RE.search(line)
            if not m:
                continue
            case.step = int(m.group(1))
            if case.first_point is None:
                case.first_point = (t, case.step)
            case.last_point = (t, case.step)
        if case.first_point and case.last_point and case.last_point[1] > case.first_point[1]:
            (t1, s1), (t2, s2) = case.first_point, case.last_point
            case.sec_per_step = (t2 - t1) / (s2 - s1)

    def finish(self, case, rc):
        self.read_progress(case)
        case.log.close()
        case.log, case.proc = None, None
        if rc < 0:  # ended by a signal (e.g. before the coordinator had installed its handler)
            rc = 128 - rc
        wall = time.monotonic() - case.t0
        case.wall_seconds = (case.wall_seconds or 0.0) + wall if case.action == "resume" else wall
        case.finished = now_iso()
        case.exit_code = rc
        out = os.path.join(self.dir, case.name)
        summary = read_json(os.path.join(out, "summary.json"))
        if rc == EXIT_BAD_INPUT and case.action == "resume" and not case.fallback_done and self.signal is None:
            # The checkpoint was refused (damaged or not this run's): start the case again.
            case.fallback_done = True
            case.action = "run"
            case.status = "pending"
            self.say("%s: its checkpoint was refused (see %s); starting it again" % (case.name, case.log_rel))
            return True
        if rc == EXIT_DONE:
            case.status = "done"
            case.step = case.steps or case.step
            if case.steps and not case.sec_per_step:
                case.sec_per_step = wall / case.steps
        elif rc == EXIT_UNSTABLE:
            case.status = "unstable"
        elif rc == EXIT_INTERRUPTED or self.signal is not None:
            case.status = "interrupted"
        else:
            case.status = "failed"
        case.result = summary_result(summary) if case.status == "done" else None
        if case.status == "done":
            self.say("%s done in %s" % (case.name, hms(wall)))
        else:
            why = ""
            if summary and summary.get("message"):
                why = ": " + summary["message"]
            self.say("%s %s (exit %d)%s; log %s" % (case.name, case.status, rc, why, case.log_rel))
        self.write_index()
        return False

    def forward(self):
        """Pass the signals received on to the running cases: the first as it came (the coordinator
        writes its output and exits 130), a second one as SIGKILL to the case's process group."""
        for case in self.cases:
            if case.proc is None or case.forwarded >= self.signals:
                continue
            try:
                if case.forwarded == 0:
                    case.proc.send_signal(self.signal)
                else:
                    os.killpg(case.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            case.forwarded = self.signals

    def on_signal(self, signum, frame):
        # Only recorded here; the main loop forwards it (a child started just now gets it too).
        self.signals += 1
        if self.signal is None:
            self.signal = signum

    def run(self):
        """Run the cases; returns the study's exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self.on_signal)
        queue = [c for c in self.cases if c.action != "skip"]
        skipped = len(self.cases) - len(queue)
        if skipped:
            self.say("%d of %d cases already done (skipped)" % (skipped, len(self.cases)))
        resumed = sum(c.action == "resume" for c in queue)
        if resumed:
            self.say("%d cases continue from their checkpoints" % resumed)
        self.write_index()
        announced = False
        last_progress = time.monotonic()
        while True:
            if self.signal is not None:
                self.forward()
                if not announced:
                    announced = True
                    waiting = [c.name for c in self.cases if c.proc is not None]
                    self.say("%s: stopping; waiting for %d running cases to write their output"
                             % (signal.Signals(self.signal).name, len(waiting)))
            while self.signal is None and queue and sum(c.proc is not None for c in self.cases) < self.args.jobs:
                self.start(queue.pop(0))
            for case in self.cases:
                if case.proc is not None:
                    rc = case.proc.poll()
                    if rc is not None and self.finish(case, rc):
                        queue.insert(0, case)  # retry from the start at once
                    elif case.proc is not None:
                        self.read_progress(case)
            running = any(c.proc is not None for c in self.cases)
            if not running and (not queue or self.signal is not None):
                break
            if time.monotonic() - last_progress >= self.args.progress:
                last_progress = time.monotonic()
                self.show_progress()
            time.sleep(0.1)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_DFL)
        self.show_progress()
        if self.tty:
            sys.stderr.write("\n")
        self.write_index()
        if self.signal is not None:
            return EXIT_INTERRUPTED
        codes = [c.exit_code for c in self.cases if c.exit_code]
        return max(codes) if codes else 0


def lock_study(study_dir):
    """Hold STUDY_DIR/.study.lock for this process: one runner per study."""
    fd = os.open(os.path.join(study_dir, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise StudyError("another study.py is running the study in %s" % study_dir) from None
    return fd


def run_study(args, command, cwd):
    study_dir = os.path.abspath(args.out)
    if args.jobs < 1:
        raise StudyError("--jobs must be at least 1, got %d" % args.jobs)
    if args.steps is not None and args.steps < 1:
        raise StudyError("--steps must be at least 1, got %d" % args.steps)
    if args.checkpoint_every is not None and args.checkpoint_every < 0:
        raise StudyError("--checkpoint-every must be 0 (none) or more, got %d" % args.checkpoint_every)
    if not args.progress > 0:
        raise StudyError("--progress must be > 0 seconds")
    coordinator = find_coordinator(args.build)
    cases = build_cases(args)
    # An existing study is locked before its cases are looked at; a new one is made only once
    # every scene has passed coordinator check.
    lock = lock_study(study_dir) if os.path.isdir(study_dir) else None
    old = read_json(os.path.join(study_dir, INDEX)) or {}
    plan(cases, study_dir, coordinator, {c.get("name"): c for c in old.get("cases", [])})
    if args.dry_run:
        width = max(len(c.name) for c in cases)
        for c in cases:
            print("%-*s  %-6s  %10s steps" % (width, c.name, c.action, c.steps))
        return 0
    try:
        for d in ("", "scenes", "logs"):
            os.makedirs(os.path.join(study_dir, d), exist_ok=True)
    except OSError as e:
        raise StudyError("cannot create the study directory %s: %s" % (study_dir, e.strerror)) from None
    if lock is None:
        lock = lock_study(study_dir)
    if old:
        gone = [c.get("name") for c in old.get("cases", []) if c.get("name") not in {x.name for x in cases}]
        if gone:
            sys.stderr.write("study: note: %d cases of the previous index are not in this command "
                             "(their directories are kept): %s\n" % (len(gone), ", ".join(gone)))
    runner = Runner(study_dir, cases, coordinator, args, command, cwd)
    code = runner.run()
    os.close(lock)
    counts = {}
    for c in cases:
        counts[c.status] = counts.get(c.status, 0) + 1
    sys.stderr.write("study: %s; index %s\n" % (", ".join("%d %s" % (n, s) for s, n in counts.items()),
                                                  os.path.join(study_dir, INDEX)))
    return code


# ---------------------------------------------------------------------------------------------
# Reading a study


def load_index(study_dir):
    index = read_json(os.path.join(study_dir, INDEX))
    if index is None:
        raise StudyError("%s: no study index (%s); run the study first" % (study_dir, INDEX))
    return index


def _case_record(index, case, study_dir):
    for c in index["cases"]:
        if c["name"] == case:
            return c
    raise StudyError("%s: no case %r (cases: %s)" % (study_dir, case, ", ".join(c["name"] for c in index["cases"])))


def read_series(path):
    """{step: (time, mean_ux)} from a series.csv."""
    rows = {}
    try:
        with open(path, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                rows[int(row["step"])] = (float(row["time"]), float(row["mean_ux"]))
    except OSError as e:
        raise StudyError("cannot read %s: %s" % (path, e.strerror)) from None
    return rows


def vv0_rows(study_dir, case):
    """[(step, t, v/v0), ...] of a case: its series.csv mean_ux over its clean companion's at the
    steps both have (nan where the clean flow's is 0)."""
    index = load_index(study_dir)
    rec = _case_record(index, case, study_dir)
    if not rec.get("clean"):
        raise StudyError("case %s has no clean companion (run the study with --clean)" % case)
    clean = _case_record(index, rec["clean"], study_dir)
    series = read_series(os.path.join(study_dir, rec["out"], "series.csv"))
    series0 = read_series(os.path.join(study_dir, clean["out"], "series.csv"))
    rows = []
    for step in sorted(set(series) & set(series0)):
        (t, u), u0 = series[step], series0[step][1]
        rows.append((step, t, u / u0 if u0 != 0 else math.nan))
    return rows


def v_over_v0(study_dir, case):
    """(t, v/v0) of a case as numpy arrays: its series.csv mean_ux over its clean companion's at
    the steps both have (a case without particles is its own clean flow: 1 everywhere)."""
    import numpy as np
    rows = vv0_rows(study_dir, case)
    return np.array([r[1] for r in rows], dtype=float), np.array([r[2] for r in rows], dtype=float)


def _log_step(study_dir, rec):
    """The latest step in a case's log (for running or interrupted cases), or None."""
    step = None
    try:
        with open(os.path.join(study_dir, rec.get("log") or os.path.join("logs", rec["name"] + ".log")),
                  encoding="utf-8", errors="replace") as f:
            for line in f:
                m = PROGRESS_RE.match(line) or RESUMED_RE.search(line)
                if m:
                    step = int(m.group(1))
    except OSError:
        pass
    return step


def format_result(result):
    if not result:
        return ""
    parts = []
    if "mean_velocity_x" in result:
        parts.append("u_x %.4g m/s" % result["mean_velocity_x"])
    if "v_over_v0" in result:
        parts.append("v/v0 %.4g" % result["v_over_v0"])
    if "agglomerate_count" in result:
        parts.append("agglomerates %d" % result["agglomerate_count"])
    if "duct_l2_error" in result:
        parts.append("duct L2 %.3g" % result["duct_l2_error"])
    return ", ".join(parts)


def print_status(study_dir):
    index = load_index(study_dir)
    rows = [("case", "status", "steps", "wall", "result")]
    for c in index["cases"]:
        steps = "%s" % c.get("steps")
        if c["status"] in ("running", "interrupted", "failed", "unstable"):
            step = _log_step(study_dir, c)
            if step is not None:
                steps = "%d/%s" % (step, c.get("steps"))
        status = c["status"] + (" (%d)" % c["exit_code"] if c["status"] not in ("done", "pending", "running")
                                and c.get("exit_code") is not None else "")
        wall = hms(c["wall_seconds"]) if c.get("wall_seconds") is not None else ""
        rows.append((c["name"], status, steps, wall, format_result(c.get("result"))))
    widths = [max(len(r[k]) for r in rows) for k in range(4)]
    for r in rows:
        print("  ".join(r[k].ljust(widths[k]) for k in range(4)) + "  " + r[4])
    counts = {}
    for c in index["cases"]:
        counts[c["status"]] = counts.get(c["status"], 0) + 1
    print("%d cases: %s" % (len(index["cases"]), ", ".join("%d %s" % (n, s) for s, n in counts.items())))
    pid = index.get("runner_pid")
    if counts.get("running") and pid:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            print("note: the runner (pid %d) is no longer running; its 'running' cases were cut off: "
                  "continue with tools/study.py resume %s" % (pid, study_dir))
        except PermissionError:
            pass
    return 0


# ---------------------------------------------------------------------------------------------
# Command line

DESCRIPTION = """Run a study: scenes (and sweeps of scene fields) as cases, side by side, resumable,
with an index of every case's state and results in STUDY_DIR/study.json."""

RUN_EPILOG = """study directory:
  STUDY_DIR/study.json          the index: every case's scene, status, exit code, times, results
  STUDY_DIR/<case>/             the coordinator's output (run.h5, series.csv, summary.json, ...)
  STUDY_DIR/scenes/<case>.pbtxt the scene the case runs (sweeps, --steps, threads applied)
  STUDY_DIR/logs/<case>.log     the coordinator's stdout and stderr

Case names: the scene's file stem, plus -FIELD=VALUE for each sweep (e.g.
duct_case1-fluid.pressure_gradient.x=2e6); clean companions end in .clean.

Running the same command again continues the study: a case whose summary.json says done and
whose scene copy is unchanged is skipped, one with a checkpoint.pb continues from it
(coordinator resume), the rest start again. Ctrl-C or SIGTERM is passed on to the running
cases, which write their output and stop (their latest checkpoint stays for the next run);
the study records them as interrupted and exits 130 (a second signal kills them).

Progress (stderr, every --progress seconds): cases done/running/pending, steps done of all
cases' steps, elapsed time and an ETA: the remaining steps of each unfinished case times its
seconds per step, divided by the number of cases running side by side. A case's seconds per
step is measured from the coordinator's progress lines in its log (or an earlier run's
summary.json); a case not yet measured gets the measured cases' seconds per fluid cell-step
times its cell count (from coordinator check), DEM-only cases the mean rate of the measured
DEM-only ones.

Exit status: 0 when every case is done, else the largest exit code of a case (2 bad input,
3 server failed, 4 unstable, 5 output error), 130 when interrupted; 2 for bad arguments or a
scene that coordinator check refuses (nothing runs then).

examples:
  tools/study.py run --out studies/duct --clean --jobs 2 scenes/paper/duct_case*.pbtxt
  tools/study.py run --out studies/gamma --sweep particles.surface_energy=1e-3,3e-3 \\
      --sweep fluid.pressure_gradient.x=1e6,2e6 --steps 2000 scenes/default.pbtxt
  tools/study.py status studies/duct"""


def make_parser():
    ap = argparse.ArgumentParser(prog="study.py", description=DESCRIPTION,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    run = sub.add_parser("run", help="run (or continue) a study", description=DESCRIPTION, epilog=RUN_EPILOG,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scenes", nargs="+", metavar="SCENE", help="scene files (.pbtxt); each is a case")
    run.add_argument("--out", required=True, metavar="STUDY_DIR", help="the study directory (created)")
    run.add_argument("--jobs", type=int, default=1, metavar="N",
                     help="cases run side by side (default 1); with N > 1 each case's fluid.threads is "
                          "set to max(1, cores // N) unless its scene sets it")
    run.add_argument("--clean", action="store_true",
                     help="also run, for each case with particles, its clean flow <case>.clean (the same "
                          "scene without the particles block) for v/v0; a case without particles is its "
                          "own clean flow; companions of cases that differ only in particles.* sweeps are "
                          "shared")
    run.add_argument("--sweep", action="append", metavar="FIELD=V1,V2,...",
                     help="run every scene with each value of a scene field given by its dotted path, e.g. "
                          "fluid.pressure_gradient.x=1e6,2e6, particles.surface_energy=1e-3,3e-3, "
                          "'geometry.surface[0].channel.open_angle=90,120' (quoted for the shell), "
                          "fluid.precision=DOUBLE,FLOAT; "
                          "values are converted to the field's type (numbers, true/false, enum names); "
                          "repeated --sweep options form the Cartesian product")
    run.add_argument("--steps", type=int, metavar="N",
                     help="run N coupling steps instead of the scene's time.steps/duration (reduced runs)")
    run.add_argument("--checkpoint-every", type=int, metavar="N",
                     help="coupling steps between checkpoints (default: about 5 %% of each case's steps; "
                          "0: none, an interrupted case then starts again)")
    run.add_argument("--build", metavar="DIR",
                     help="build directory with the coordinator (default: $LBMDEM_BUILD, else the first "
                          "of build-release/, build/ at the repository root that has one)")
    run.add_argument("--progress", type=float, default=5.0, metavar="S",
                     help="seconds between progress updates (default 5)")
    run.add_argument("--dry-run", action="store_true",
                     help="list the cases and what each needs (run, resume, skip), run nothing")

    resume = sub.add_parser("resume", help="continue the study that STUDY_DIR/study.json recorded",
                            description="Rerun the command recorded in STUDY_DIR/study.json (from the "
                                        "directory it was run in): done cases are skipped, interrupted "
                                        "ones continue from their checkpoints.")
    resume.add_argument("study_dir", metavar="STUDY_DIR")
    resume.add_argument("--jobs", type=int, metavar="N", help="override the recorded --jobs")
    resume.add_argument("--build", metavar="DIR", help="override the recorded --build")
    resume.add_argument("--progress", type=float, metavar="S", help="override the recorded --progress")

    status = sub.add_parser("status", help="print the study's cases as a table",
                            description="Print STUDY_DIR/study.json as a table: case, status (exit code), "
                                        "steps (step reached for unfinished cases), wall time, results.")
    status.add_argument("study_dir", metavar="STUDY_DIR")

    vv0 = sub.add_parser("vv0", help="print v/v0 of a case over time (CSV)",
                         description="Print step,time,v_over_v0 (CSV): the case's mean_ux in series.csv "
                                     "over its clean companion's at each step both have (study run with "
                                     "--clean).")
    vv0.add_argument("study_dir", metavar="STUDY_DIR")
    vv0.add_argument("case", metavar="CASE")
    return ap


def main(argv=None):
    argv = list(sys.argv if argv is None else argv)
    parser = make_parser()
    args = parser.parse_args(argv[1:])
    try:
        if args.command == "run":
            return run_study(args, argv, os.getcwd())
        if args.command == "resume":
            study_dir = os.path.abspath(args.study_dir)
            index = load_index(study_dir)
            command = index.get("command") or []
            try:
                recorded = parser.parse_args(command[1:])
            except SystemExit:
                raise StudyError("%s: the recorded command cannot be read: %s" % (study_dir, command)) from None
            if recorded.command != "run":
                raise StudyError("%s: the recorded command is not a run: %s" % (study_dir, command))
            cwd = index.get("cwd") or os.getcwd()
            try:
                os.chdir(cwd)
            except OSError as e:
                raise StudyError("cannot enter the study's working directory %s: %s" % (cwd, e.strerror)) from None
            recorded.out = study_dir
            recorded.dry_run = False
            if args.jobs is not None:
                recorded.jobs = args.jobs
            if args.build is not None:
                recorded.build = os.path.abspath(args.build)
            if args.progress is not None:
                recorded.progress = args.progress
            return run_study(recorded, command, cwd)
        if args.command == "status":
            return print_status(os.path.abspath(args.study_dir))
        if args.command == "vv0":
            print("step,time,v_over_v0")
            for step, t, ratio in vv0_rows(os.path.abspath(args.study_dir), args.case):
                print("%d,%r,%r" % (step, t, ratio))
            return 0
    except StudyError as e:
        sys.stderr.write("study.py: error: %s\n" % e)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        sys.stderr.write("study.py: interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `study.py vv0 ... | head`: the reader has gone, nothing to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
