"""Property-based fuzzing of the scene loaders (Hypothesis, derandomized: the same examples on
every run). TOML scene files, glTF JSON (KHR_lights_punctual lights, nodes and their transforms,
cameras, authored DECAL / POINT_LIGHT nodes) and OBJ text, valid documents with parts replaced by
arbitrary JSON / TOML values, are loaded in-process (a TOML scene is also built with no device,
which places its generated decals and lights). The property: the scene loads (and builds) and
validates, or the loader raises SceneError / ValueError with a one-line message; never another
exception, never more than a few seconds for one file."""
import json
import math
import time
from datetime import timedelta
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, load_scene

from gltf_files import floor_document

# Each example is loaded in-process at 16x9 (nothing is rendered); all three tests together stay
# well under a minute on two cores.
FUZZ = settings(derandomize=True, max_examples=120, deadline=timedelta(seconds=5), database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SECONDS_PER_FILE = 5.0

# Numbers that break loaders: zero, negative, beyond float32, non-finite, huge integers.
nasty_floats = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 1e-30, 1e-300, 1e18, 1e19, 1e38, 1e39, 1e200,
                                -1e39, math.inf, -math.inf, math.nan])
nasty_ints = st.sampled_from([0, 1, 2, 3, -1, -7, 4, 99, 2 ** 31, 2 ** 63, 10 ** 30])
scalars = st.one_of(st.none(), st.booleans(), nasty_ints, nasty_floats, st.floats(allow_nan=True),
                    st.integers(-10, 10), st.text(max_size=8))
json_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)), max_leaves=12)
vec = lambda n: st.lists(st.one_of(nasty_floats, st.floats(-10, 10)), min_size=n, max_size=n)  # noqa: E731


def _one_line(exc: Exception) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg and "Traceback" not in msg, repr(msg)


def _check(path: Path, build: bool = False):
    """The property, for one file; with `build`, for the scene built from it too."""
    t0 = time.perf_counter()
    try:
        scene = load_scene(str(path), width=16, height=9)
    except (SceneError, ValueError) as exc:
        _one_line(exc)
    else:
        scene.validate()  # what loaded is a scene the renderer takes, not one that fails later
        if build:
            try:
                built = build_scene(SceneSpec(scene=str(path), width=16, height=9))
            except (SceneError, ValueError) as exc:
                _one_line(exc)
            else:
                built.validate()
    assert time.perf_counter() - t0 < SECONDS_PER_FILE, f"{path.name}: {time.perf_counter() - t0:.1f} s"


# -- glTF ---------------------------------------------------------------------------------------------
def _floor_doc() -> dict:
    return floor_document(
        [{"mesh": 0, "name": "floor"},
         {"name": "lamp", "translation": [0.0, 1.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
         {"name": "DECAL.1.0", "translation": [0.0, 0.1, 0.0], "scale": [0.5, 0.5, 0.2], "children": []}],
        lights=[{"type": "point", "intensity": 1.0, "range": 2.0}],
        cameras=[{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1, "zfar": 100.0}}])


# Where a replacement goes: a path of keys / indices into the document.
GLTF_SPOTS = [
    ("extensions",), ("extensions", "KHR_lights_punctual"), ("extensions", "KHR_lights_punctual", "lights"),
    ("extensions", "KHR_lights_punctual", "lights", 0), ("extensions", "KHR_lights_punctual", "lights", 0, "type"),
    ("extensions", "KHR_lights_punctual", "lights", 0, "color"),
    ("extensions", "KHR_lights_punctual", "lights", 0, "intensity"),
    ("extensions", "KHR_lights_punctual", "lights", 0, "range"), ("extensions", "KHR_lights_punctual", "lights", 0, "name"),
    ("nodes",), ("nodes", 0), ("nodes", 1), ("nodes", 0, "mesh"), ("nodes", 0, "children"), ("nodes", 1, "name"),
    ("nodes", 2, "name"), ("nodes", 1, "extensions"), ("nodes", 1, "extensions", "KHR_lights_punctual"),
    ("nodes", 1, "extensions", "KHR_lights_punctual", "light"), ("nodes", 1, "children"), ("nodes", 2, "children"),
    ("nodes", 0, "camera"), ("nodes", 1, "camera"), ("cameras",), ("cameras", 0), ("cameras", 0, "perspective"),
    ("cameras", 0, "perspective", "yfov"), ("cameras", 0, "perspective", "znear"), ("scene",), ("scenes",),
    ("scenes", 0, "nodes"), ("meshes",), ("meshes", 0, "primitives"), ("accessors", 0, "min"), ("accessors", 0, "count"),
]
TRANSFORM_SPOTS = [(i, key) for i in range(3) for key in ("translation", "rotation", "scale", "matrix")]


def _put(doc, where, value):
    d = doc
    for k in where[:-1]:
        if isinstance(d, dict) and k in d or isinstance(d, list) and isinstance(k, int) and k < len(d):
            d = d[k]
        else:
            return
    if isinstance(d, dict) or isinstance(d, list) and isinstance(where[-1], int) and where[-1] < len(d):
        d[where[-1]] = value


def _transform(key):
    n = {"translation": 3, "rotation": 4, "scale": 3, "matrix": 16}[key]
    return st.one_of(vec(n), vec(n - 1), json_values)


gltf_edits = st.lists(st.one_of(
    st.tuples(st.sampled_from(GLTF_SPOTS), json_values),
    st.sampled_from(TRANSFORM_SPOTS).flatmap(lambda s: st.tuples(st.just(("nodes",) + s), _transform(s[1]))),
), min_size=1, max_size=3)


@FUZZ
@given(edits=gltf_edits, binary=st.booleans())
def test_fuzzed_gltf_loads_or_is_one_line(tmp_path_factory, edits, binary):
    doc = _floor_doc()
    for where, value in edits:
        _put(doc, where, value)
    body = json.dumps(doc, allow_nan=True).encode()
    d = tmp_path_factory.mktemp("gltf")
    if binary:  # the same document as a .glb's JSON chunk (its buffer stays a data URI)
        body += b" " * (-len(body) % 4)
        p = d / "f.glb"
        p.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (20 + len(body)).to_bytes(4, "little")
                      + len(body).to_bytes(4, "little") + b"JSON" + body)
    else:
        p = d / "f.gltf"
        p.write_bytes(body)
    _check(p)


# -- TOML scene files ------------------------------------------------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string for these characters
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


toml_scalars = st.one_of(st.booleans(), nasty_ints, nasty_floats, st.integers(-10, 10), st.floats(-10, 10),
                         st.text(alphabet="abcfloremsh.", max_size=8))
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["a", "count", "x"]), inner, max_size=2)),
    max_leaves=10)
# Values shaped like what each key takes, and anything at all.
shaped = {
    "position": vec(3), "target": vec(3), "up": vec(3), "center": st.lists(vec(3), min_size=1, max_size=3),
    "normal": vec(3), "half_extents": vec(3), "color": vec(3), "sun_direction": vec(3), "sun_color": vec(3),
    "count": st.one_of(st.integers(-2, 6), st.just(10 ** 12)), "rotation": st.lists(vec(3), min_size=3, max_size=3),
}
TABLE_KEYS = {
    "": ["seed", "name", "scale", "sun_direction", "sun_color", "ambient", "angle_fade", "bogus"],
    "camera": ["position", "target", "up", "fov_y_deg", "near", "far"],
    "cameras.top": ["position", "target", "fov_y_deg", "near"],
    "decals": ["count", "size", "size_jitter", "rotation_deg", "thickness", "layers", "seed", "visible_only",
               "center", "half_extents", "normal", "spin_deg", "rotation", "layer", "weight", "material", "opacity"],
    "lights": ["count", "height", "intensity", "intensity_jitter", "seed", "visible_only", "position", "color"],
}
toml_entries = st.lists(st.sampled_from([(t, k) for t, ks in TABLE_KEYS.items() for k in ks]).flatmap(
    lambda tk: st.tuples(st.just(tk), st.one_of(shaped.get(tk[1], toml_values), toml_values))), max_size=6)


@FUZZ
@given(source=st.sampled_from(['base = "floor"', 'mesh = "m.obj"', 'mesh = "nosuch.glb"', 'base = 3', ""]),
       entries=toml_entries)
def test_fuzzed_toml_scene_loads_or_is_one_line(tmp_path_factory, source, entries):
    d = tmp_path_factory.mktemp("toml")
    (d / "m.obj").write_text("v -5 0 -5\nv 5 0 -5\nv 5 0 5\nv -5 0 5\nf 1 3 2\nf 1 4 3\n")
    tables: dict = {}
    for (table, key), value in entries:
        tables.setdefault(table, {})[key] = value
    lines = [source] + [f"{k} = {_toml_value(v)}" for k, v in tables.pop("", {}).items()]
    for table, kv in tables.items():
        lines += [f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in kv.items()]
    p = d / "s.toml"
    p.write_text("\n".join(lines) + "\n")
    _check(p, build=True)


@FUZZ
@given(data=st.binary(max_size=64))
def test_fuzzed_bytes_as_toml_or_gltf_are_one_line(tmp_path_factory, data):
    d = tmp_path_factory.mktemp("bytes")
    for name in ("b.toml", "b.gltf", "b.glb", "b.obj"):
        (d / name).write_bytes(data)
        _check(d / name)


# -- OBJ text ---------------------------------------------------------------------------------------------
obj_number = st.one_of(st.integers(-5, 5).map(str), nasty_floats.map(repr), st.sampled_from(["nan", "inf", "1e39", "x"]))
obj_index = st.one_of(st.integers(-6, 8), st.sampled_from([0, 99, 2 ** 40])).map(str)
obj_lines = st.lists(st.one_of(
    st.lists(obj_number, min_size=2, max_size=4).map(lambda xs: "v " + " ".join(xs)),
    st.lists(obj_index, min_size=1, max_size=5).map(lambda xs: "f " + " ".join(xs)),
    st.lists(obj_number, min_size=3, max_size=3).map(lambda xs: "vn " + " ".join(xs)),
    st.sampled_from(["o part", "g group", "usemtl nosuch", "mtllib missing.mtl", "# note", "s 1", "vt 0.5 0.5",
                     "f 1/1/1 2/2/2 3/3/3", "f 1//1 2//1 3//1", "l 1 2"]),
), max_size=10)
VALID_OBJ = ["v 0 0 0", "v 1 0 0", "v 1 0 1", "v 0 0 1", "f 1 3 2", "f 1 4 3"]


@FUZZ
@given(lines=obj_lines, keep_valid=st.booleans())
def test_fuzzed_obj_loads_or_is_one_line(tmp_path_factory, lines, keep_valid):
    p = tmp_path_factory.mktemp("obj") / "m.obj"
    p.write_text("\n".join((VALID_OBJ if keep_valid else []) + lines) + "\n")
    _check(p)
