"""The automatic viewpoint (harness.viewpoint): a level is seen from inside its largest open
space, a plain object from outside, framed whole, both quickly, and `render` says which it took."""
import base64
import json
import time
from pathlib import Path

import numpy as np
import pytest

from harness.cli import main as cli
from harness.measure import one_frame
from harness.placement import View
from harness.workload import SceneSpec, build_scene
from harness.scene import load_scene
from harness.viewpoint import openness

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "scenes"
W, H = 160, 90
# a unit cube's corners (index = 4x + 2y + z) and its faces as quads, counter-clockwise seen
# from outside: -x, +x, -y, +y, -z, +z
CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
QUADS = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def _box_triangles(inward=False, skip=()):
    tris = []
    for k, (a, b, c, d) in enumerate(QUADS):
        if k not in skip:
            tris += [(a, c, b), (a, d, c)] if inward else [(a, b, c), (a, c, d)]
    return tris


def _obj(path, verts, tris):
    path.write_text("".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in verts) +
                    "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in tris))
    return path


def _gltf(path, verts, tris):
    pos = np.asarray(verts, np.float32)
    idx = np.asarray(tris, np.uint16).reshape(-1)
    blob = pos.tobytes() + idx.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"byteLength": len(blob),
                        "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                           {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                          "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                         {"bufferView": 1, "componentType": 5123, "count": len(idx), "type": "SCALAR"}]}
    path.write_text(json.dumps(doc))
    return path


def _sphere(n=16):
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n, endpoint=False), indexing="ij")
    verts = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], -1).reshape(-1, 3)
    tris = []
    for i in range(n):
        for j in range(2 * n):
            a, b = i * 2 * n + j, i * 2 * n + (j + 1) % (2 * n)
            tris += [(a, b, b + 2 * n), (a, b + 2 * n, a + 2 * n)]
    return verts, tris


QUAD = (np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]), [(0, 2, 1), (0, 3, 2)])


def _objects(tmp):
    return {"box.obj": _obj(tmp / "box.obj", CORNERS, _box_triangles()),
            "box.gltf": _gltf(tmp / "box.gltf", CORNERS, _box_triangles()),
            "quad.obj": _obj(tmp / "quad.obj", *QUAD)}


def _inside(cam, lo, hi):
    return bool(np.all(cam.position > lo) and np.all(cam.position < hi))


@pytest.mark.parametrize("name", ["box.obj", "box.gltf", "quad.obj"])
def test_a_plain_object_is_framed_from_outside_quickly_with_visible_work(ctx, tmp_path, monkeypatch, name):
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))  # computed, not cached
    path = _objects(tmp_path)[name]
    t = time.perf_counter()
    sc = build_scene(SceneSpec(scene=str(path), decals=200, width=W, height=H), ctx)
    took = time.perf_counter() - t
    assert took < 5.0, f"{name}: the scene took {took:.1f} s"
    line = next(n for n in sc.notes if n.startswith("viewpoint: "))
    assert "an object" in line and "from outside" in line, line
    lo, hi = sc.geometry.positions.min(0), sc.geometry.positions.max(0)
    assert not _inside(sc.camera, lo - 1e-6, hi + 1e-6)
    # framed whole: every corner of the bounds projects into the image
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    assert sc.camera.in_frustum(corners).all()
    res = one_frame(ctx, sc, decals="brute-force", lights="none")
    # the floor's work at this height is 14.7 * (90 / 180)^2 = 3.7 pixels a decal (harness.placement)
    assert res.counters["decal_overlaps"] / len(sc.decals) >= 2


def test_a_closed_room_is_a_level_seen_from_inside(ctx, tmp_path, monkeypatch):
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))
    # a 10 x 4 x 6 room (walls facing in) with a solid pillar standing in it
    room = CORNERS * [10.0, 4.0, 6.0] + [0.0, 2.0, 0.0]
    pillar = CORNERS * [0.6, 4.0, 0.6] + [2.0, 2.0, 1.0]
    verts = np.concatenate([room, pillar])
    tris = _box_triangles(inward=True) + [tuple(i + 8 for i in t) for t in _box_triangles()]
    path = _obj(tmp_path / "room.obj", verts, tris)
    o = openness(load_scene(str(path)).geometry)
    assert o.kind == "level" and o.open_fraction > 0.5
    sc = build_scene(SceneSpec(scene=str(path), decals=200, width=W, height=H), ctx)
    line = next(n for n in sc.notes if n.startswith("viewpoint: "))
    assert "a level" in line and "from inside" in line, line
    assert _inside(sc.camera, room.min(0), room.max(0))
    assert not _inside(sc.camera, pillar.min(0), pillar.max(0))
    assert View.render(ctx, sc).covered.all()  # inside a closed room every pixel sees a wall


def test_render_prints_which_kind_it_took_and_why(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))
    path = _objects(tmp_path)["box.obj"]
    assert cli(["render", "--scene", str(path), "--decals", "20", "--resolution", "64x36", "--frames", "1",
                "-o", str(tmp_path / "box.png")]) == 0
    out = capsys.readouterr().out
    assert "viewpoint: an object (the camera inside would see the back of its surface in 6 of 6 directions" in out
    # a second run takes the viewpoint from the cache and still says why
    assert cli(["render", "--scene", str(path), "--decals", "20", "--resolution", "64x36", "--frames", "1",
                "-o", str(tmp_path / "box.png")]) == 0
    out = capsys.readouterr().out
    assert "viewpoint: an object" in out and "from the scene cache" in out


@pytest.mark.parametrize("shape, why", [
    ("sphere", "back of its surface"),            # a closed solid: inside it, its back faces
    ("open box", "back of its surface"),          # a box with its top open, faces out
    ("quad", "a flat mesh"),                      # nothing around but its plane
])
def test_plain_shapes_are_objects(tmp_path, shape, why):
    verts, tris = {"sphere": _sphere(), "open box": (CORNERS, _box_triangles(skip=(3,))), "quad": QUAD}[shape]
    o = openness(load_scene(str(_obj(tmp_path / "s.obj", verts, tris))).geometry)
    assert o.kind == "object" and why in o.reason(), o.reason()


def test_a_room_open_to_the_sky_is_a_level(tmp_path):
    o = openness(load_scene(str(_obj(tmp_path / "court.obj", CORNERS * 8, _box_triangles(inward=True, skip=(3,))))).geometry)
    assert o.kind == "level", o.reason()


@pytest.mark.skipif(not (SHARED / "sponza" / "sponza.glb").exists(), reason="shared scene data missing: no sponza.glb")
def test_sponza_is_a_level_seen_from_its_courtyard():
    o = openness(load_scene(str(SHARED / "sponza" / "sponza.glb")).geometry)
    assert o.kind == "level"
    # the courtyard's floor (../shared/scenes/sponza/README.md): x -14.3..13.0, z -6.4..5.7; under the roof
    x, y, z = o.stand
    assert -14.3 < x < 13.0 and -6.4 < z < 5.7 and 0 < y < 13.4, o.stand
