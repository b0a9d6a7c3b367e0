"""Bad scene input, case by case: each malformed file or flag ends in one line naming the file,
field and value (SceneError / ValueError, exit code 2), in seconds, never a traceback and never
a silently wrong scene.

Run as a script (`python tests/test_bad_input.py`) it prints the case matrix: per case whether
it gave a message, a traceback, was accepted, or ran past a time limit, and the counts."""
import copy
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # as a script
    sys.path.insert(0, str(ROOT))

from harness.cli import main as cli  # noqa: E402
from harness.scene import SceneError, load_scene  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))  # as a script too
from gltf_files import floor_document  # noqa: E402

# A message is one line; the checks below must give it well within this.
CASE_SECONDS = 20


def gltf_doc(nodes_extra=(), lights=()):
    """A floor quad (4 vertices, 2 triangles) as node 0, then `nodes_extra`, with an embedded buffer."""
    return floor_document([{"mesh": 0}] + [copy.deepcopy(n) for n in nodes_extra], lights=list(lights))


POINT = {"type": "point", "intensity": 1.0}
LIT = {"extensions": {"KHR_lights_punctual": {"light": 0}}, "translation": [0.0, 1.0, 0.0]}


def lit_doc(**edit):
    """One point light on node 1; `edit` replaces parts: light=, node=, extension=, khr=, nodes=."""
    d = gltf_doc([LIT], [POINT])
    if "light" in edit:
        d["extensions"]["KHR_lights_punctual"]["lights"] = [edit["light"]]
    if "lights" in edit:
        d["extensions"]["KHR_lights_punctual"]["lights"] = edit["lights"]
    if "node" in edit:
        d["nodes"][1] = edit["node"]
    if "khr" in edit:
        d["extensions"]["KHR_lights_punctual"] = edit["khr"]
    if "extensions" in edit:
        d["extensions"] = edit["extensions"]
    if "nodes" in edit:
        d["nodes"] = edit["nodes"]
    return d


def _json(doc):
    # allow_nan: JSON has no inf, but Python's reader takes `Infinity` (and 1e999), so files can hold it
    return json.dumps(doc, allow_nan=True)


def _write(tmp, name, content):
    p = tmp / name
    if isinstance(content, dict):
        content = _json(content)
    if isinstance(content, str):
        p.write_text(content)
    else:
        p.write_bytes(content)
    return p


# -- load cases: (id, file name, content, substrings the message must hold) ------------------------------
GARBAGE = bytes(range(256)) * 4
LOAD_CASES = [
    ("gltf-extensions-int", "a.gltf", lit_doc(extensions=5), ["a.gltf", "extensions", "5"]),
    ("gltf-khr-int", "a.gltf", lit_doc(khr=5), ["a.gltf", "KHR_lights_punctual", "5"]),
    ("gltf-lights-int", "a.gltf", lit_doc(khr={"lights": 7}), ["a.gltf", "lights", "7", "list"]),
    ("gltf-khr-list", "a.gltf", lit_doc(khr=[1]), ["a.gltf", "KHR_lights_punctual", "[1]"]),
    ("gltf-light-list", "a.gltf", lit_doc(light=[1, 2]), ["a.gltf", "light 0", "[1, 2]"]),
    ("gltf-node-list", "a.gltf", lit_doc(node=[0, 1]), ["a.gltf", "node 1", "[0, 1]"]),
    ("gltf-node-extension-string", "a.gltf", lit_doc(node={"extensions": {"KHR_lights_punctual": "0"}}),
     ["a.gltf", "node 1", "KHR_lights_punctual", "'0'"]),
    ("gltf-node-extensions-list", "a.gltf", lit_doc(node={"extensions": ["KHR_lights_punctual"]}),
     ["a.gltf", "node 1", "extensions"]),
    ("gltf-nodes-int", "a.gltf", lit_doc(nodes=3), ["a.gltf", "nodes", "3"]),
    ("gltf-nodes-dict", "a.gltf", lit_doc(nodes={"a": {}}), ["a.gltf", "nodes", "'a'"]),
    ("gltf-range-1e200", "a.gltf", lit_doc(light={**POINT, "range": 1e200}), ["a.gltf", "light 0", "range", "1e+200"]),
    ("gltf-range-1e30", "a.gltf", lit_doc(light={**POINT, "range": 1e30}), ["a.gltf", "light 0", "range", "1e+30"]),
    ("gltf-intensity-1e39", "a.gltf", lit_doc(light={**POINT, "intensity": 1e39}), ["a.gltf", "intensity", "1e+39"]),
    # with two lights declared, `true` passed for light 1 (a bool is an int in Python)
    ("gltf-light-index-true", "a.gltf", lit_doc(node={**LIT, "extensions": {"KHR_lights_punctual": {"light": True}}},
                                                lights=[POINT, POINT]), ["a.gltf", "node 1", "light", "true"]),
    ("gltf-light-translation-1e39", "a.gltf", lit_doc(node={**LIT, "translation": [1e39, 0, 0]}),
     ["a.gltf", "node 1", "translation", "1e+39"]),
    ("gltf-mesh-translation-1e39", "a.gltf", gltf_doc([{"mesh": 0, "translation": [0, 1e39, 0]}]),
     ["a.gltf", "node 1", "translation", "1e+39"]),
    # each transform within bounds, their product not
    ("gltf-mesh-under-a-chain-of-scales", "a.gltf", {**gltf_doc([{"scale": [1e10, 1e10, 1e10], "children": [2]},
                                                                {"scale": [1e10, 1, 1], "children": [3]}, {"mesh": 0}]),
                                                     "scenes": [{"nodes": [0, 1]}]},
     ["a.gltf", "node '3'", "after its node's transform", "5e+20"]),
    ("gltf-light-under-a-chain-of-scales", "a.gltf", gltf_doc([{"scale": [1e10, 1e10, 1e10], "children": [2]},
                                                              {"scale": [1e10, 1, 1], "children": [3]}, LIT], [POINT]),
     ["a.gltf", "node 2", "world transform", "1e+20"]),
    ("gltf-child-out-of-range", "a.gltf", gltf_doc([{"children": [9]}]), ["a.gltf", "node 1", "children", "9"]),
    ("gltf-child-string", "a.gltf", gltf_doc([{"children": ["x"]}]), ["a.gltf", "node 1", "children", "'x'"]),
    ("gltf-mesh-index-out-of-range", "a.gltf", gltf_doc([{"mesh": 4}]), ["a.gltf", "node 1", "mesh", "4"]),
    ("gltf-infinite-scale", "a.gltf", gltf_doc([{"name": "DECAL.1.0", "scale": [float("inf"), 1, 1]}]),
     ["a.gltf", "node 1", "scale", "inf"]),
    ("gltf-scale-1e39", "a.gltf", gltf_doc([{"mesh": 0, "scale": [1e39, 1, 1]}]), ["a.gltf", "node 1", "scale", "1e+39"]),
    ("gltf-zero-quaternion", "a.gltf", gltf_doc([{"mesh": 0, "rotation": [0, 0, 0, 0]}]),
     ["a.gltf", "node 1", "rotation", "unit"]),
    ("gltf-rotation-3-numbers", "a.gltf", gltf_doc([{"mesh": 0, "rotation": [0, 0, 1]}]),
     ["a.gltf", "node 1", "rotation"]),
    ("gltf-matrix-short", "a.gltf", gltf_doc([{"mesh": 0, "matrix": [1, 0, 0]}]), ["a.gltf", "node 1", "matrix"]),
    ("gltf-integer-node-name", "a.gltf", gltf_doc([{"mesh": 0, "name": 7}]), ["a.gltf", "node 1", "name", "7"]),
    ("gltf-empty", "a.gltf", "", ["a.gltf"]),
    ("gltf-garbage", "a.gltf", GARBAGE, ["a.gltf"]),
    ("glb-garbage", "a.glb", GARBAGE, ["a.glb"]),
    ("glb-empty", "a.glb", b"", ["a.glb"]),
    ("glb-short-json-chunk", "a.glb", b"glTF" + (2).to_bytes(4, "little") + (40).to_bytes(4, "little")
     + (400).to_bytes(4, "little") + b"JSON" + b"{}", ["a.glb"]),
    ("toml-garbage", "s.toml", GARBAGE, ["s.toml"]),
    ("toml-empty", "s.toml", "", ["s.toml", "base", "mesh"]),
    ("toml-decal-centre-1e39", "s.toml", 'base = "floor"\n[decals]\ncenter = [[1e39, 0.0, 0.0]]\n',
     ["s.toml", "decals.center", "1e+39"]),
    ("toml-light-position-1e39", "s.toml", 'base = "floor"\n[lights]\nposition = [[0.0, 1e39, 0.0]]\n',
     ["s.toml", "lights.position", "1e+39"]),
    ("toml-light-intensity-1e39", "s.toml", 'base = "floor"\n[lights]\nposition = [[0.0, 1.0, 0.0]]\n'
     'intensity = 1e39\n', ["s.toml", "lights.intensity", "1e+39"]),
    ("toml-half-extents-1e39", "s.toml", 'base = "floor"\n[decals]\ncenter = [[0.0, 0.0, 0.0]]\n'
     'half_extents = [1e39, 1.0, 1.0]\n', ["s.toml", "decals.half_extents", "1e+39"]),
    ("toml-camera-1e39", "s.toml", 'base = "floor"\n[camera]\nposition = [1e39, 1.0, 0.0]\n',
     ["s.toml", "camera.position", "1e+39"]),
    ("toml-fov-1e-6", "s.toml", 'base = "floor"\n[camera]\nfov_y_deg = 1e-6\n', ["s.toml", "fov_y_deg", "1e-06"]),
    ("toml-decal-size-1e39", "s.toml", 'base = "floor"\n[decals]\ncount = 3\nsize = 1e39\n',
     ["s.toml", "decals.size", "1e+39"]),
    ("obj-face-99", "m.obj", "v 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 3\nf 1 3 99\n", ["m.obj", "99", "3 vertices"]),
    ("obj-vertices-1e38", "m.obj", "v 0 0 0\nv 1e38 0 0\nv 1e38 0 1e38\nf 1 2 3\n", ["m.obj", "vertex 1", "1e+38"]),
    ("obj-empty", "m.obj", "", ["m.obj"]),
    ("obj-garbage", "m.obj", GARBAGE, ["m.obj"]),
]


def _load(path):
    return load_scene(str(path), width=32, height=18)


def _check_message(exc, must):
    msg = str(exc)
    assert msg and "\n" not in msg and "Traceback" not in msg, msg
    for m in must:
        assert m in msg, f"{m!r} not in {msg!r}"


@pytest.mark.parametrize("case", LOAD_CASES, ids=[c[0] for c in LOAD_CASES])
def test_bad_file_is_one_line_naming_the_field(tmp_path, case):
    _, name, content, must = case
    p = _write(tmp_path, name, content)
    t0 = time.perf_counter()
    with pytest.raises(SceneError) as e:
        _load(p)
    _check_message(e.value, must)
    assert time.perf_counter() - t0 < CASE_SECONDS


@pytest.mark.parametrize("name", ["d.toml", "d.gltf", "d.glb", "d.obj"])
def test_a_directory_as_the_scene_is_named(tmp_path, name):
    (tmp_path / name).mkdir()
    with pytest.raises(SceneError) as e:
        _load(tmp_path / name)
    _check_message(e.value, [name, "directory"])


@pytest.mark.parametrize("name, content", [("u.toml", 'base = "floor"\n'), ("u.gltf", _json(gltf_doc())),
                                           ("u.obj", "v 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 3\n")])
def test_an_unreadable_scene_file_is_named(tmp_path, monkeypatch, name, content):
    """Without permission to read (simulated: the tests may run as root, who reads anything)."""
    p = _write(tmp_path, name, content)
    real_open = open

    def no_permission(file, *a, **k):
        if Path(str(file)).name == name:
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *a, **k)
    import builtins
    import io
    monkeypatch.setattr(builtins, "open", no_permission)
    monkeypatch.setattr(io, "open", no_permission)
    with pytest.raises(SceneError) as e:
        _load(p)
    _check_message(e.value, [name, "Permission denied"])


# -- command-line cases: (id, argv tail, substrings the message must hold) -----------------------------------
CLI_CASES = [
    ("decal-size-1e-30", ["render", "--decals", "3", "--decal-size", "1e-30"], ["--decal-size", "1e-30"]),
    ("decal-size-1e39", ["render", "--decals", "3", "--decal-size", "1e39"], ["--decal-size", "1e+39"]),
    ("tau-1e-300", ["render", "--lights", "3", "--tau", "1e-300"], ["--tau", "1e-300"]),
    ("output-empty", ["render", "-o", ""], ["-o", "empty"]),
    ("reflection-roughness-nan", ["render", "--reflection-roughness", "nan"], ["--reflection-roughness", "nan"]),
    ("reflection-bounces-minus-7", ["render", "--reflection-bounces", "-7"], ["--reflection-bounces", "-7"]),
    ("compare-shading-raster", ["compare", "--shading", "raster"], ["--shading", "raster", "deferred"]),
    ("camera-fov-1e-6", ["render", "--decals", "3", "--camera", "0,5,0:0,0,1:0.000001"], ["--camera", "fov_y_deg"]),
    ("camera-at-1e38", ["render", "--decals", "3", "--camera", "1e38,5,0:0,0,1"], ["--camera", "1e+38"]),
]


@pytest.mark.parametrize("case", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_bad_flag_is_one_line_naming_the_flag(tmp_path, capsys, case):
    _, argv, must = case
    out = [] if argv[0] != "render" or "-o" in argv else ["-o", str(tmp_path / "r.png")]
    t0 = time.perf_counter()
    assert cli(argv + ["--resolution", "32x18"] + out) == 2
    err = capsys.readouterr().err.strip()
    _check_message(err, must)
    assert time.perf_counter() - t0 < CASE_SECONDS


# -- placement that cannot succeed is said in seconds -------------------------------------------------------
def test_a_flat_mesh_in_a_toml_scene_gets_its_decals_in_seconds(tmp_path):
    """The automatic camera of a flat mesh stood in its plane, seeing only edges: generated decals
    found no front-facing surface and the search drew points for minutes. (A declared scale: the
    decals are placed with no device, from the mesh's own camera.)"""
    from harness.workload import SceneSpec, build_scene
    (tmp_path / "q.obj").write_text("v -5 0 -5\nv 5 0 -5\nv 5 0 5\nv -5 0 5\nf 1 3 2\nf 1 4 3\n")
    (tmp_path / "s.toml").write_text('mesh = "q.obj"\nscale = 1.0\n[decals]\ncount = 10\n')
    t0 = time.perf_counter()
    scene = build_scene(SceneSpec(scene=str(tmp_path / "s.toml"), width=32, height=18))
    assert len(scene.decals) == 10 and scene.camera.position[1] > 1.0
    assert time.perf_counter() - t0 < CASE_SECONDS


def test_a_view_that_sees_no_surface_is_refused_in_seconds():
    import dataclasses
    from harness.scene import builtin_scene, scatter_decals
    scene = builtin_scene("floor", width=32, height=18)
    sky = dataclasses.replace(scene.camera, position=[0.0, 50.0, 0.0], target=[0.0, 100.0, 1.0], fov_y_deg=1.0)
    sky.__post_init__()
    t0 = time.perf_counter()
    with pytest.raises(SceneError, match=r"only 0 of 1000 surface samples visible .*drew [1-9]\d+ area-weighted "
                                         r"points.*widen the field of view") as e:
        scatter_decals(dataclasses.replace(scene, camera=sky), 1000)
    _check_message(e.value, ["floor", "fov_y_deg 1.0"])
    assert time.perf_counter() - t0 < CASE_SECONDS


def test_a_tau_too_small_for_float32_radii_is_refused_by_the_scene_model():
    from harness.scene import Lights
    lights = Lights(np.zeros((2, 3)), np.ones((2, 3)), np.array([0.05, 1.0]))
    with pytest.raises(SceneError, match=r"tau = 1e-300: light 0's radius sqrt\(I / tau\) = 2.236068e\+149"):
        lights.radius(1e-300)
    assert np.allclose(lights.radius(1.0), np.sqrt([0.05, 1.0]))


# -- as a script: the case matrix ----------------------------------------------------------------------------
class _TimeUp(Exception):
    pass


def _classify(run, must) -> str:
    """'message' (one line holding `must`), 'wrong message', 'accepted', 'traceback' or 'slow'."""
    import contextlib
    import io

    def up(*_):
        raise _TimeUp()
    signal.signal(signal.SIGALRM, up)
    signal.alarm(60)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = run()
        if rc != 2:
            return "accepted"
        text = err.getvalue().strip()
    except (SceneError, ValueError) as exc:
        text = str(exc)
    except _TimeUp:
        return "slow"
    except Exception:
        return "traceback"
    finally:
        signal.alarm(0)
    if "\n" in text or "Traceback" in text:
        return "traceback"
    return "message" if all(m in text for m in must) else "wrong message"


def matrix() -> dict:
    import tempfile
    counts: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        runs = [(cid, must, lambda c=(name, content): _load(_write(tmp, *c)) and 0)
                for cid, name, content, must in LOAD_CASES]
        for name in ("d.toml", "d.gltf", "d.glb", "d.obj"):
            (tmp / name).mkdir()
            runs.append((f"directory-{name}", [name, "directory"], lambda n=name: _load(tmp / n) and 0))
        for cid, argv, must in CLI_CASES:
            out = [] if argv[0] != "render" or "-o" in argv else ["-o", str(tmp / "r.png")]
            runs.append((cid, must, lambda a=argv + ["--resolution", "32x18"] + out: cli(a)))
        for cid, must, run in runs:
            t0 = time.perf_counter()
            kind = _classify(run, must)
            print(f"{cid:34s} {kind:14s} {time.perf_counter() - t0:6.1f} s", flush=True)
            counts[kind] = counts.get(kind, 0) + 1
    print(f"{sum(counts.values())} cases: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return counts


if __name__ == "__main__":
    matrix()
