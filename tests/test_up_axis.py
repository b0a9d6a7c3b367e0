"""A loaded mesh's up axis: glTF is +y by its spec, an OBJ's is detected from its horizontal
faces (or chosen with --up), and the scene is turned so that it becomes +y, saying so in its notes."""
import numpy as np
import pytest

from harness.cli import main
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, builtin_scene, load_scene
from harness.scene.loader import resolve_scene_path
from harness.scene.up_axis import ROTATIONS, UP_CHOICES

from test_gltf_lights import _gltf, _light_node


def _write_obj(path, geom, R=np.eye(3)):
    """`geom` as an OBJ with positions and normals turned by R."""
    p, n = geom.positions @ R.T, geom.normals.astype(np.float64) @ R.T
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in p] + [f"vn {x:.17g} {y:.17g} {z:.17g}" for x, y, z in n]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in geom.indices.astype(np.int64) + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def _quad_obj(path, corners):
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in corners) + "f 1 2 3\nf 1 3 4\n")
    return path


def test_every_up_axis_has_a_proper_rotation_to_y():
    assert set(ROTATIONS) == set(UP_CHOICES) - {"auto"}
    for axis, R in ROTATIONS.items():
        v = np.zeros(3)
        v["xyz".index(axis[-1])] = -1.0 if axis.startswith("-") else 1.0
        np.testing.assert_allclose(R @ v, [0, 1, 0], atol=0, err_msg=axis)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=0, err_msg=axis)
        assert np.linalg.det(R) == pytest.approx(1.0), axis


def _room():
    """A 12 x 12 floor, four 3 m walls facing in, and two crates."""
    from harness.scene import MAT_WALL, Geometry, _box, _floor_grid
    from harness.scene.builtin import _quads
    walls = _quads([[0, 1.5, -6], [0, 1.5, 6], [-6, 1.5, 0], [6, 1.5, 0]],
                   [[6, 0, 0], [-6, 0, 0], [0, 0, 6], [0, 0, -6]], [[0, 1.5, 0]] * 4, MAT_WALL)
    return Geometry.concat([_floor_grid(12.0, 6, 0), walls, _box([1, 0, 1], [2, 1, 2], 0),
                            _box([-3, 0, 2], [-2, 1.5, 3], 0)])


@pytest.mark.parametrize("name", ["floor", "room"])
def test_a_z_up_obj_is_detected_and_turned_back(tmp_path, name):
    original = _room() if name == "room" else builtin_scene(name).geometry
    path = _write_obj(tmp_path / f"{name}.obj", original, ROTATIONS["z"].T)  # y-up written as z-up
    sc = load_scene(str(path))
    sc.validate()
    assert len(sc.notes) == 1 and sc.notes[0].startswith("up: +z, turned to +y (detected: "), sc.notes
    assert "--up y keeps the file as written" in sc.notes[0]
    g = sc.geometry
    assert g.num_triangles == original.num_triangles
    for got, want in zip(g.bounds(), original.bounds()):
        np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(g.face_normals(), original.face_normals(), atol=1e-9)  # winding kept
    np.testing.assert_allclose(g.normals[g.indices], original.normals[original.indices], atol=1e-6)
    lo, hi = g.bounds()
    assert np.all(sc.camera.position >= lo) and np.all(sc.camera.position <= hi)


def test_up_y_keeps_an_obj_as_written(tmp_path):
    R = ROTATIONS["z"].T
    path = _write_obj(tmp_path / "floor.obj", builtin_scene("floor").geometry, R)
    sc = load_scene(str(path), up="y")
    assert sc.notes == ("up: +y (as asked)",)
    lo, hi = builtin_scene("floor").geometry.bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) @ R.T
    for got, want in zip(sc.geometry.bounds(), (corners.min(0), corners.max(0))):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_a_y_up_obj_stays_as_written(tmp_path):
    original = _room()
    sc = load_scene(str(_write_obj(tmp_path / "room.obj", original)))
    assert sc.notes[0].startswith("up: +y (detected: ") and "faces ±y" in sc.notes[0]
    np.testing.assert_allclose(sc.geometry.positions[sc.geometry.indices], original.positions[original.indices])


def test_a_gltf_stays_y_up_and_turns_with_its_lights_when_asked(tmp_path):
    # A floor quad at y = 0 (flat, so detection would have no say) and a light at (1, 0.5, -2).
    path = _gltf(tmp_path / "lit.gltf", [{"type": "point", "intensity": 1.0}], [_light_node(0, [1.0, 0.5, -2.0])])
    sc = load_scene(str(path))
    assert sc.notes[0] == "up: +y (glTF's convention)"
    assert [n for n in sc.notes[1:] if not n.startswith(("lights: 1 from lit.gltf", "normals: 1 of 1"))] == []
    np.testing.assert_allclose(sc.lights.position[0], [1.0, 0.5, -2.0])
    turned = load_scene(str(path), up="z")
    assert turned.notes[0] == "up: +z, turned to +y (as asked)"
    np.testing.assert_allclose(turned.lights.position[0], [1.0, -2.0, -0.5])  # (x, y, z) -> (x, z, -y)
    np.testing.assert_allclose(turned.geometry.face_normals()[:, 2], -1.0)  # the floor (+y) is a wall now


@pytest.mark.parametrize("corners, why", [
    # a lone wall facing x: all of its area faces one axis, but a wall and a floor look alike
    ([[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 0]], "the mesh is flat along x"),
    # a closed cube: every axis carries the same area
    ("cube", "no axis clearly ahead"),
    # the arena: its thick walls (boxes, both sides) carry about as much area as its floor
    ("arena", "no axis clearly ahead, 37 % of the surface area faces ±z, 33 % ±y, 30 % ±x; kept as written, "
              "+y as OBJ files usually are; --up x or --up z"),
])
def test_a_mesh_with_no_clear_up_axis_stays_y_up_with_a_note(tmp_path, corners, why):
    if corners == "cube":
        from harness.scene import _box
        path = _write_obj(tmp_path / "cube.obj", _box([0, 0, 0], [1, 1, 1], 0, skip=""))
    elif corners == "arena":
        path = _write_obj(tmp_path / "arena.obj", builtin_scene("arena").geometry, ROTATIONS["z"].T)
    else:
        path = _quad_obj(tmp_path / "wall.obj", corners)
    sc = load_scene(str(path))
    assert sc.notes[0].startswith("up: +y (not detected: ") and why in sc.notes[0], sc.notes


def _shares_obj(path, x, y):
    """An OBJ with x % of its area facing +x, y % facing +y and the rest facing (1, 1, 1), apart
    from each other (so it is flat along no axis): a model with few flat faces."""
    rest = 100.0 - x - y
    a, b, L = np.sqrt(2 * x), np.sqrt(2 * y), np.sqrt(2 * rest / np.sqrt(3))  # right triangles; (L,0,0),(0,L,0),(0,0,L)
    corners = [[5, 0, 0], [5, a, 0], [5, 0, a], [0, -5, 0], [0, -5, b], [b, -5, 0], [L, 0, 0], [0, L, 0], [0, 0, L]]
    path.write_text("".join(f"v {p} {q} {r}\n" for p, q, r in corners) + "f 1 2 3\nf 4 5 6\nf 7 8 9\n")
    return path


@pytest.mark.parametrize("x, y", [
    (13, 9),   # a creature's flank ahead of its floor by 1.4x, and most of it curved
    (42, 30),  # flat enough, but a 1.4x lead is no clear lead
    (20, 4),   # a clear lead, but four fifths of the surface face no axis
])
def test_an_axis_only_a_little_ahead_is_not_taken_for_up(tmp_path, x, y):
    from harness.scene.up_axis import horizontal_shares
    sc = load_scene(str(_shares_obj(tmp_path / "model.obj", x, y)))
    np.testing.assert_allclose(horizontal_shares(sc.geometry), [x / 100, y / 100, 0], atol=1e-9)
    assert sc.notes[0] == (f"up: +y (not detected: no axis clearly ahead, {x} % of the surface area faces ±x, {y} % ±y, "
                           "0 % ±z; kept as written, +y as OBJ files usually are; --up x or --up z to turn it)"), sc.notes
    assert load_scene(str(tmp_path / "model.obj"), up="x").notes[0] == "up: +x, turned to +y (as asked)"


def test_render_prints_the_up_axis_it_took(tmp_path, capsys):
    path = _write_obj(tmp_path / "room.obj", _room(), ROTATIONS["z"].T)
    assert main(["render", "--scene", str(path), "--resolution", "48x27", "--frames", "1",
                 "-o", str(tmp_path / "r.png")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert any(line.startswith("up: +z, turned to +y (detected: ") for line in out), out


def test_a_bad_up_value_is_one_clear_error(tmp_path, capsys):
    path = _quad_obj(tmp_path / "q.obj", [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]])
    with pytest.raises(SceneError, match=r"up = 'w': must be one of auto, x, y, z"):
        load_scene(str(path), up="w")
    assert main(["render", "--scene", str(path), "--up", "w"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--up 'w': must be one of auto, x, y, z" in err[0], err


def test_an_up_axis_for_a_built_in_scene_is_an_error_naming_the_flag(tmp_path):
    with pytest.raises(SceneError, match=r"^--up 'z': floor is a built-in scene, \+y up"):
        build_scene(SceneSpec(scene="floor", up="z"))
    toml = tmp_path / "s.toml"
    toml.write_text('base = "arena"\n')
    with pytest.raises(SceneError, match=r"^--up 'x': .*s.toml: base = 'arena' is a built-in scene"):
        build_scene(SceneSpec(scene=str(toml), up="x"))


def test_a_toml_scene_passes_up_to_its_mesh(tmp_path):
    _write_obj(tmp_path / "floor.obj", builtin_scene("floor").geometry, ROTATIONS["z"].T)
    toml = tmp_path / "s.toml"
    toml.write_text('mesh = "floor.obj"\n')
    assert load_scene(str(toml)).notes[0].startswith("up: +z")
    assert load_scene(str(toml), up="y").notes == ("up: +y (as asked)",)


def test_a_sweep_up_axis_reaches_the_scene_and_names_its_own_points():
    from harness.sweep import AXES, scene_spec
    from harness.sweep.spec import point_id
    p = {k: knob.default for k, knob in AXES.items()}
    assert scene_spec({**p, "up": "z"}).up == "z"
    assert point_id({**p, "up": "z"}) != point_id(p)


@pytest.mark.parametrize("spec", ["../shared/scenes/zdm2/zdm2.obj", "../shared/scenes/steelribs/steelribs.obj"])
def test_real_obj_levels_are_detected_y_up(spec):
    path = resolve_scene_path(spec)
    if not path.is_file():
        pytest.skip(f"shared scene data missing: no {spec} beside the repository")
    sc = load_scene(str(path))
    assert sc.notes[0].startswith("up: +y (detected: "), sc.notes
