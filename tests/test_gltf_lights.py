"""Point lights authored in a glTF file (KHR_lights_punctual) load with their node transforms,
colours, intensities and ranges; a malformed light is one clear error."""
import json
import struct

import numpy as np
import pytest

from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, load_scene
from harness.constants import PAPER_TAU

from gltf_files import floor_document


def _gltf(path, lights, nodes_extra):
    """A floor quad (4 vertices, 2 triangles) and light nodes, as a .gltf with an embedded buffer."""
    doc = floor_document([{"mesh": 0}] + nodes_extra, lights=lights)
    path.write_text(json.dumps(doc))
    return path


def _light_node(light, translation=None, children=None, **kw):
    n = {"extensions": {"KHR_lights_punctual": {"light": light}}, **kw}
    if translation is not None:
        n["translation"] = translation
    if children:
        n["children"] = children
    return n


def test_point_lights_load_with_their_transforms(tmp_path):
    lights = [{"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 3.0, "range": 2.0},
              {"type": "point", "intensity": 0.2}]
    nodes = [_light_node(0, [1.0, 0.5, -2.0]),
             # a parent translated by (0, 1, 0) and scaled 2x, its child light at (1, 0, 0)
             {"translation": [0.0, 1.0, 0.0], "scale": [2.0, 2.0, 2.0], "children": [3]},
             _light_node(1, [1.0, 0.0, 0.0])]
    sc = load_scene(str(_gltf(tmp_path / "lit.gltf", lights, nodes)))
    li = sc.lights
    assert len(li) == 2
    assert np.allclose(li.position[0], [1.0, 0.5, -2.0]) and np.allclose(li.position[1], [2.0, 1.0, 0.0])
    assert np.allclose(li.color[0], [1.0, 0.5, 0.25]) and np.allclose(li.color[1], [1.0, 1.0, 1.0])
    # the file's intensity is kept (candela); the range is the light's own cut-off radius
    assert np.isclose(li.intensity[0], 3.0) and np.isclose(li.radius(PAPER_TAU)[0], 2.0, rtol=1e-6)
    # without a range: the suite's radius sqrt(I / tau)
    assert np.isclose(li.intensity[1], 0.2) and np.isclose(li.radius(PAPER_TAU)[1], (0.2 / PAPER_TAU) ** 0.5, rtol=1e-6)


def test_authored_lights_are_kept_unless_lights_are_asked_for(ctx, tmp_path):
    path = _gltf(tmp_path / "lit.gltf", [{"type": "point", "intensity": 1.0, "range": 3.0}],
                 [_light_node(0, [0.0, 0.5, 0.0])])
    kept = build_scene(SceneSpec(scene=str(path), width=64, height=36), ctx)
    assert len(kept.lights) == 1
    scattered = build_scene(SceneSpec(scene=str(path), lights=20, width=64, height=36), ctx)
    assert len(scattered.lights) == 20


@pytest.mark.parametrize("light, match", [
    ({"type": "spot", "intensity": 1.0}, "type 'spot': only point lights"),
    ({"type": "point", "intensity": -1.0}, "intensity = -1.0"),
    ({"type": "point", "range": 0}, "range = 0"),
    ({"type": "point", "color": [1, 2]}, "color"),
])
def test_a_malformed_light_is_one_clear_error(tmp_path, light, match):
    path = _gltf(tmp_path / "bad.gltf", [light], [_light_node(0, [0.0, 1.0, 0.0])])
    with pytest.raises(SceneError, match=match) as e:
        load_scene(str(path))
    assert "light 0" in str(e.value) and "bad.gltf" in str(e.value)


def test_a_light_node_naming_no_light_is_an_error(tmp_path):
    path = _gltf(tmp_path / "bad.gltf", [], [_light_node(3, [0.0, 1.0, 0.0])])
    with pytest.raises(SceneError, match="no such light"):
        load_scene(str(path))


def test_binary_gltf_json_chunk_is_read(tmp_path):
    from harness.scene.gltf_lights import gltf_json
    body = json.dumps({"asset": {"version": "2.0"}}).encode()
    body += b" " * (-len(body) % 4)
    glb = b"glTF" + struct.pack("<II", 2, 12 + 8 + len(body)) + struct.pack("<II", len(body), 0x4E4F534A) + body
    (tmp_path / "a.glb").write_bytes(glb)
    assert gltf_json(tmp_path / "a.glb")["asset"]["version"] == "2.0"
