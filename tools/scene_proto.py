"""The scene schema (proto/scene.proto) as a Python module, for the tools that read or write scenes.

protoc (Debian's protobuf-compiler, a build dependency) compiles the schema once into a cache
directory beside the user's other caches; a changed schema is compiled again. Needs Debian's
python3-protobuf.

    from scene_proto import load_scene, scene_text
    scene = load_scene("scenes/paper/duct_case1.pbtxt")   # a lbmdem.scene.Scene message
    scene.fluid.pressure_gradient.x = 2e6
    open("x.pbtxt", "w").write(scene_text(scene))
"""
import hashlib
import importlib.util
import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))
PROTO = os.path.join(ROOT, "proto", "scene.proto")
_module = None


def module():
    """The generated scene_pb2 module (compiled on first use)."""
    global _module
    if _module is not None:
        return _module
    with open(PROTO, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()[:16]
    cache = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "lbmdem", digest)
    target = os.path.join(cache, "scene_pb2.py")
    if not os.path.exists(target):
        os.makedirs(cache, exist_ok=True)
        tmp = cache + ".tmp%d" % os.getpid()
        os.makedirs(tmp, exist_ok=True)
        subprocess.run(["protoc", "--python_out=" + tmp, "-I" + os.path.dirname(PROTO), PROTO], check=True)
        os.replace(os.path.join(tmp, "scene_pb2.py"), target)
        os.rmdir(tmp)
    spec = importlib.util.spec_from_file_location("lbmdem_scene_pb2", target)
    _module = importlib.util.module_from_spec(spec)
    sys.modules["lbmdem_scene_pb2"] = _module
    spec.loader.exec_module(_module)
    return _module


def parse_scene(text):
    from google.protobuf import text_format
    scene = module().Scene()
    text_format.Parse(text, scene)
    return scene


def load_scene(path):
    with open(path, encoding="utf-8-sig") as f:
        return parse_scene(f.read())


def scene_text(scene):
    from google.protobuf import text_format
    return text_format.MessageToString(scene)
