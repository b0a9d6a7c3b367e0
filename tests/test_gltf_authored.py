"""Decals and point lights authored as named glTF nodes (DECAL.<weight>.<layer>, POINT_LIGHT...)
load as the scene's own, with their boxes from the node transforms and their marker meshes left
out of the geometry; a malformed one is one clear error naming the file and the node."""
import base64
import dataclasses
import json
import math
import struct

import numpy as np
import pytest

from conftest import render
from harness.workload import SceneSpec, build_scene
from harness.scene import Camera, SceneError, load_scene
from harness.constants import PAPER_TAU

# A floor quad (mesh 0, 2 triangles at y = 0) and Blender's default cube (mesh 1, [-1, 1]^3).
_FLOOR = np.array([[-5, 0, -5], [5, 0, -5], [5, 0, 5], [-5, 0, 5]], np.float32)
_FLOOR_IDX = np.array([0, 2, 1, 0, 3, 2], np.uint16)
_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float32)
_CUBE_IDX = np.array([0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1,
                      2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3], np.uint16)


def _rotation(axis, deg):
    """(3x3 rotation, glTF quaternion x, y, z, w) about `axis` by `deg` degrees."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    t = math.radians(deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    R = np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k  # Rodrigues
    return R, [*(a * math.sin(t / 2)), math.cos(t / 2)]


R_TILTED, Q_TILTED = _rotation([1.0, 2.0, 0.5], 50.0)


def _doc(nodes, cube=_CUBE, lights=()):
    """The glTF document and its buffer: node 0 the floor, then `nodes` (the cube is mesh 1)."""
    blob = _FLOOR.tobytes() + _FLOOR_IDX.tobytes() + cube.tobytes() + _CUBE_IDX.tobytes()
    views = [(0, 48), (48, 12), (60, 96), (156, 72)]
    roots = [0] + [i + 1 for i, n in enumerate(nodes) if not n.pop("child", False)]  # "child": not a root
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": roots}],
        "nodes": [{"mesh": 0, "name": "Floor"}] + nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
                   {"name": "Cube", "primitives": [{"attributes": {"POSITION": 2}, "indices": 3}]}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": o, "byteLength": n} for o, n in views],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [-5, 0, -5], "max": [5, 0, 5]},
                      {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
                      {"bufferView": 2, "componentType": 5126, "count": 8, "type": "VEC3",
                       "min": cube.min(0).tolist(), "max": cube.max(0).tolist()},
                      {"bufferView": 3, "componentType": 5123, "count": 36, "type": "SCALAR"}],
    }
    if lights:
        doc["extensionsUsed"] = ["KHR_lights_punctual"]
        doc["extensions"] = {"KHR_lights_punctual": {"lights": list(lights)}}
    return doc, blob


def _write(path, nodes, external=False, **kw):
    """`nodes` after the floor as a .gltf (the buffer embedded, or beside it with `external`) or .glb."""
    doc, blob = _doc(nodes, **kw)
    if external:
        (path.parent / "buffer.bin").write_bytes(blob)
        doc["buffers"] = [{"byteLength": len(blob), "uri": "buffer.bin"}]
    if path.suffix == ".glb":  # the buffer as the binary chunk
        doc["buffers"] = [{"byteLength": len(blob)}]
        body = json.dumps(doc).encode()
        body += b" " * (-len(body) % 4)
        chunks = struct.pack("<II", len(body), 0x4E4F534A) + body + struct.pack("<II", len(blob), 0x004E4942) + blob
        path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks)
    else:
        path.write_text(json.dumps(doc))
    return path


def _authored_nodes():
    return [
        # node 1: rotated, non-uniformly scaled, named as Blender names a duplicate
        {"name": "DECAL.0.5.1.001", "mesh": 1, "translation": [1.0, 0.2, 1.5], "rotation": Q_TILTED,
         "scale": [2.0, 0.5, 0.25]},
        # node 2: an empty moved by (0, 0, -2); node 3, its child, a decal with a material name
        {"name": "Group", "translation": [0.0, 0.0, -2.0], "children": [3]},
        {"name": "DECAL.2.0.ring", "mesh": 1, "translation": [-2.0, 0.0, 0.0], "scale": [1.0, 1.0, 0.5],
         "child": True},
        # node 4: a point light, its radius the node's scale
        {"name": "POINT_LIGHT", "mesh": 1, "translation": [0.0, 1.0, 0.0], "scale": [2.0, 2.0, 2.0]},
        # node 5: a POINT_LIGHT carrying a KHR_lights_punctual light: that light, not a second one
        {"name": "POINT_LIGHT.001", "mesh": 1, "translation": [3.0, 0.5, 0.0],
         "extensions": {"KHR_lights_punctual": {"light": 0}}},
    ]


def _check_authored(sc):
    sc.validate()
    assert sc.geometry.num_triangles == 2  # the floor only: the marker cubes are not geometry
    assert sc.geometry.bounds()[1][1] == 0.0
    d = sc.decals
    assert len(d) == 2
    np.testing.assert_allclose(d.center, [[1.0, 0.2, 1.5], [-2.0, 0.0, -2.0]], atol=1e-6)
    np.testing.assert_allclose(d.rotation[0], R_TILTED, atol=1e-6)  # columns = local x, y, z
    np.testing.assert_allclose(d.rotation[1], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(d.half_extents, [[2.0, 0.5, 0.25], [1.0, 1.0, 0.5]], atol=1e-6)
    np.testing.assert_allclose(d.weight, [0.5, 2.0], atol=1e-6)
    assert d.layer.tolist() == [1, 0]
    assert [sc.decal_materials.names[m] for m in d.material] == ["splat", "ring"]
    li = sc.lights
    assert len(li) == 2  # the KHR light, then the named one
    np.testing.assert_allclose(li.position, [[3.0, 0.5, 0.0], [0.0, 1.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(li.color[1], [1.0, 1.0, 1.0])
    assert li.radius(PAPER_TAU)[1] == pytest.approx(2.0, rel=1e-6)


@pytest.mark.parametrize("suffix, external", [(".gltf", False), (".gltf", True), (".glb", False)])
def test_named_nodes_are_the_scenes_decals_and_lights(tmp_path, suffix, external):
    path = _write(tmp_path / f"authored{suffix}", _authored_nodes(), external=external,
                  lights=[{"type": "point", "intensity": 0.5, "range": 1.0}])
    _check_authored(load_scene(str(path)))


def test_an_authored_decal_is_rendered(ctx, tmp_path):
    sc = load_scene(str(_write(tmp_path / "authored.gltf", _authored_nodes()[:4])))
    cam = Camera(np.array([0.0, 5.0, 7.0]), np.array([0.0, 0.0, 0.0]), fov_y_deg=60.0, near=0.05, far=50.0,
                 width=64, height=36)
    for k in range(len(sc.decals)):
        one = dataclasses.replace(sc, camera=cam, decals=sc.decals.subset([k]))
        _, counters, _ = render(ctx, one, decals="brute-force", lights="none")
        assert counters["decal_overlaps"] > 0, k


def test_generated_items_replace_the_authored_ones(ctx, tmp_path):
    path = str(_write(tmp_path / "authored.gltf", _authored_nodes()[:4]))
    kept = build_scene(SceneSpec(scene=path, width=64, height=36), ctx)
    assert (len(kept.decals), len(kept.lights)) == (2, 1)
    scattered = build_scene(SceneSpec(scene=path, decals=7, lights=5, width=64, height=36), ctx)
    assert (len(scattered.decals), len(scattered.lights)) == (7, 5)


def test_the_up_axis_turns_authored_items_with_the_geometry(tmp_path):
    sc = load_scene(str(_write(tmp_path / "authored.gltf", _authored_nodes()[:4])), up="z")
    R = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], np.float64)  # z-up to y-up: (x, y, z) -> (x, z, -y)
    np.testing.assert_allclose(sc.decals.center[0], R @ [1.0, 0.2, 1.5], atol=1e-6)
    np.testing.assert_allclose(sc.decals.rotation[0], R @ R_TILTED, atol=1e-6)
    np.testing.assert_allclose(sc.lights.position[0], R @ [0.0, 1.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("node, match", [
    ({"name": "DECAL.x.1"}, r"node 1 \('DECAL.x.1'\): weight = 'x': expected a number > 0"),
    ({"name": "DECAL.0.5.9"}, r"node 1 \('DECAL.0.5.9'\): layer = '9': expected an integer in 0..3"),
    ({"name": "DECAL.0.1"}, r"node 1 \('DECAL.0.1'\): weight = '0': expected a number > 0"),
    ({"name": "DECAL.1"}, r"node 1 \('DECAL.1'\): expected DECAL.<weight>.<layer>"),
    ({"name": "DECAL.1.0.chalk"}, r"node 1 \('DECAL.1.0.chalk'\): material = 'chalk': not a decal material"),
    # a rotated child of a non-uniformly scaled parent: node 2 is sheared
    ({"name": "Parent", "scale": [1.0, 3.0, 1.0], "children": [2]}, r"node 2 \('DECAL.1.0'\): .*sheared"),
    ({"name": "DECAL.1.0", "scale": [-1.0, 1.0, 1.0]}, r"node 1 \('DECAL.1.0'\): .*mirrored"),
    ({"name": "DECAL.1.0", "scale": [1.0, 0.0, 1.0]}, r"node 1 \('DECAL.1.0'\): scale = \[1.0, 0.0, 1.0\]"),
    ({"name": "POINT_LIGHT", "scale": [0.0, 0.0, 0.0]}, r"node 1 \('POINT_LIGHT'\): scale = 0"),
])
def test_a_malformed_authored_node_is_one_clear_error(tmp_path, node, match):
    nodes = [node]
    if node["name"] == "Parent":
        nodes.append({"name": "DECAL.1.0", "rotation": _rotation([0, 0, 1], 45.0)[1], "child": True})
    with pytest.raises(SceneError, match=match) as e:
        load_scene(str(_write(tmp_path / "bad.gltf", nodes)))
    assert "bad.gltf" in str(e.value) and "\n" not in str(e.value)


def test_a_marker_mesh_with_its_scale_applied_is_an_error(tmp_path):
    # Blender's Apply Scale moves the size into the mesh, where the box is not read from
    path = _write(tmp_path / "applied.gltf", [{"name": "DECAL.1.0", "mesh": 1}], cube=_CUBE * 2)
    with pytest.raises(SceneError, match=r"node 1 \('DECAL.1.0'\): its mesh spans .*not Blender's default cube"):
        load_scene(str(path))


@pytest.mark.parametrize("name", ["Decal.1.0", "DECALS", "POINT_LIGHTS_group", "Cube"])
def test_other_names_are_plain_geometry(tmp_path, name):
    sc = load_scene(str(_write(tmp_path / "plain.gltf", [{"name": name, "mesh": 1}])))
    assert len(sc.decals) == 0 and len(sc.lights) == 0
    assert sc.geometry.num_triangles == 2 + 12
