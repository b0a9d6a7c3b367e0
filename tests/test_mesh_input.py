"""Bad mesh files are one clear error naming the file and what is wrong, never a silently
smaller mesh or a traceback later: non-finite vertices, faces past the vertices (OBJ and glTF)."""
import json

import numpy as np

import pytest

from harness.scene import SceneError, load_scene

from test_gltf_lights import _gltf


def test_a_non_finite_vertex_is_named(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv nan 0 1\nv 0 0 1\nf 1 2 3\nf 1 3 4\n")
    with pytest.raises(SceneError, match=r"nan.obj.*vertex 2 = \[nan, 0.0, 1.0\] is not finite"):
        load_scene(str(p))


def test_an_obj_face_past_the_vertices_is_an_error(tmp_path):
    p = tmp_path / "idx.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 3\nf 1 3 9\n")
    with pytest.raises(SceneError, match=r"idx.obj: line 5: 'f 1 3 9' refers to vertex 9; the file has 3 vertices"):
        load_scene(str(p))


def test_a_gltf_face_past_the_vertices_is_an_error(tmp_path):
    p = _gltf(tmp_path / "idx.gltf", [], [])
    doc = json.loads(p.read_text())
    # indices as uint16 after the 48 position bytes: make the last index 9 (there are 4 vertices)
    import base64
    blob = bytearray(base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1]))
    blob[48 + 10:48 + 12] = (9).to_bytes(2, "little")
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob)).decode()
    p.write_text(json.dumps(doc))
    with pytest.raises(SceneError, match=r"idx.gltf.*(refers to a vertex|cannot load)"):
        load_scene(str(p))


_CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (0, 1) for y in (0, 1) for z in (0, 1)) + \
    "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\nf 3 4 8 7\nf 1 3 7 5\nf 2 6 8 4\n"


def _normals_agree_with_faces(scene) -> float:
    """The smallest cosine between a vertex's normal and the geometric normal of a face using it."""
    g = scene.geometry
    fn = g.face_normals()
    return float(np.min(np.einsum("tkc,tc->tk", g.normals[g.indices].astype(np.float64), fn)))


def test_an_obj_without_normals_is_shaded_flat_and_says_so(tmp_path):
    p = tmp_path / "box.obj"
    p.write_text(_CUBE_OBJ)
    sc = load_scene(str(p))
    # Every corner carries its own face's normal: no averaged corner makes the cube bulge.
    assert _normals_agree_with_faces(sc) > 0.999
    assert any("normals: 1 of 1 meshes have none in the file: shaded flat" in n for n in sc.notes)


def test_an_obj_with_a_smoothing_group_is_shaded_smooth(tmp_path):
    p = tmp_path / "smooth.obj"
    p.write_text("s 1\n" + _CUBE_OBJ)
    sc = load_scene(str(p))
    # Averaged corners on a cube lean ~55 degrees off each face: what the author asked for.
    assert _normals_agree_with_faces(sc) < 0.9
    assert not any("shaded flat" in n for n in sc.notes)


_PNG = ("data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGP4z8AAAAMBAQDJ/pLvAAAAAElFTkSuQmCC")


def _texture_notes(scene):
    return [n for n in scene.notes if n.startswith("textures:")]


def test_a_gltf_with_textured_materials_says_once_that_textures_are_not_modelled(tmp_path):
    p = _gltf(tmp_path / "tex.gltf", [], [])
    doc = json.loads(p.read_text())
    doc["images"], doc["textures"] = [{"uri": _PNG}], [{"source": 0}]
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "baseColorFactor": [1, 0, 0, 1]}},
                        {"normalTexture": {"index": 0}}, {"pbrMetallicRoughness": {"baseColorFactor": [0, 1, 0, 1]}}]
    doc["meshes"][0]["primitives"][0]["material"] = 0
    p.write_text(json.dumps(doc))
    sc = load_scene(str(p))
    assert _texture_notes(sc) == ["textures: 2 of 3 materials have textures, not modelled: a surface is its "
                                  "material's colour, roughness and metalness factors"], sc.notes
    np.testing.assert_allclose(sc.materials.albedo[0], [1, 0, 0])  # the factor, not the (white) texture
    del doc["materials"][:2], doc["meshes"][0]["primitives"][0]["material"]
    p.write_text(json.dumps(doc))
    assert _texture_notes(load_scene(str(p))) == []


def test_an_obj_whose_mtl_names_textures_says_so_even_when_the_image_is_missing(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl red\nKd 1 0 0\nmap_Kd missing.png\n\nnewmtl plain\nKd 0 0 1\n"
                                    "newmtl bumpy\nKd 1 1 1\n  bump -bm 0.5 h.png\n")
    p = tmp_path / "box.obj"
    p.write_text("mtllib m.mtl\nusemtl red\n" + _CUBE_OBJ)
    assert _texture_notes(load_scene(str(p))) == ["textures: 2 of 3 materials have textures, not modelled: a "
                                                  "surface is its material's colour, roughness and metalness factors"]
    (tmp_path / "m.mtl").write_text("newmtl plain\nKd 0 0 1\n")
    assert _texture_notes(load_scene(str(p))) == []
    # one mtllib statement may name several files
    (tmp_path / "more.mtl").write_text("newmtl wood\nmap_Kd wood.png\n")
    p.write_text("mtllib m.mtl more.mtl\nusemtl plain\n" + _CUBE_OBJ)
    assert _texture_notes(load_scene(str(p)))[0].startswith("textures: 1 of 2 materials have textures")
