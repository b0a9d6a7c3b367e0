"""Scenes by name (built-in, and found in the scene folders beside the repository), a glTF's
cameras as the scene's named viewpoints, KHR_lights_punctual lights with their own intensity
and range, and the scene cache that spares a second run the viewpoint search."""
import json
import math
import os

import numpy as np
import pytest

from harness.cli import main
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, load_scene
from harness.scene import catalog
from harness.scene.catalog import REPOSITORY, found_scenes
from harness.constants import PAPER_TAU

from gltf_files import floor_document

SHARED = REPOSITORY.parent / "shared" / "scenes"


def _room(path, cameras=True, lights=True, orthographic=False):
    """A 10 x 10 floor; a camera node 'view' at (0, 3, 8) pitched down 20 degrees, and an unnamed
    one; three point lights with ranges 6, 8, 10 (intensities 20, 30, 40 cd)."""
    a = math.radians(-20)
    nodes = [{"mesh": 0}]
    parts = {}  # floor_document's lights and top-level keys
    if cameras:
        persp = {"type": "perspective", "perspective": {"yfov": 0.9, "znear": 0.1, "zfar": 100}}
        ortho = {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}
        parts["cameras"] = [ortho if orthographic else persp, {**persp, "perspective": {"yfov": 0.5, "znear": 0.2}}]
        nodes += [{"name": "view", "camera": 0, "translation": [0, 3, 8],
                   "rotation": [math.sin(a / 2), 0, 0, math.cos(a / 2)]},
                  {"camera": 1, "translation": [4, 2, 0]}]
    if lights:
        parts["lights"] = [
            {"type": "point", "color": [1, 0.8, 0.6], "intensity": 20, "range": 6},
            {"type": "point", "intensity": 30, "range": 8},
            {"type": "point", "intensity": 40, "range": 10}]
        nodes += [{"extensions": {"KHR_lights_punctual": {"light": i}}, "translation": t}
                  for i, t in enumerate([[-2, 1, 0], [2, 1, 0], [0, 1, -3]])]
    doc = floor_document(nodes, **parts)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


def test_gltf_cameras_are_the_scenes_named_viewpoints(tmp_path):
    sc = load_scene(str(_room(tmp_path / "lit_room.gltf")), width=64, height=36)
    assert list(sc.cameras) == ["view", "camera1"]  # by node name, else camera<k>
    cam = sc.camera  # the first is the default
    assert sc.camera_authored
    np.testing.assert_allclose(cam.position, [0, 3, 8])
    # local -z pitched down by 20 degrees about x
    np.testing.assert_allclose(cam.forward(), [0, -math.sin(math.radians(20)), -math.cos(math.radians(20))], atol=1e-9)
    assert cam.fov_y_deg == pytest.approx(math.degrees(0.9)) and cam.near == 0.1 and cam.far == 100
    assert (cam.width, cam.height) == (64, 36)
    other = sc.cameras["camera1"]
    np.testing.assert_allclose(other.forward(), [0, 0, -1], atol=1e-9)
    assert other.far > other.near  # no zfar: the automatic camera's far plane
    assert any(n.startswith("camera: view") for n in sc.notes)
    picked = build_scene(SceneSpec(scene=str(tmp_path / "lit_room.gltf"), camera="camera1", width=64, height=36))
    np.testing.assert_allclose(picked.camera.position, [4, 2, 0])
    assert "camera: camera1 (--camera camera1)" in picked.notes


def test_gltf_cameras_turn_with_the_up_axis(tmp_path):
    sc = load_scene(str(_room(tmp_path / "lit_room.gltf")), up="z")
    # +z up turned to +y: the file's (0, 3, 8) is at (0, 8, -3)
    np.testing.assert_allclose(sc.camera.position, [0, 8, -3], atol=1e-9)


def test_orthographic_cameras_are_skipped_and_the_perspective_ones_kept(tmp_path):
    persp = {"type": "perspective", "perspective": {"yfov": 0.9, "znear": 0.1}}
    ortho = {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}}
    doc = floor_document([{"mesh": 0}, {"name": "view", "camera": 0, "translation": [0, 3, 8]},
                          {"name": "top", "camera": 1, "translation": [0, 10, 0]},
                          {"name": "side", "camera": 0, "translation": [4, 2, 0]}], cameras=[persp, ortho])
    path = tmp_path / "two_kinds.gltf"
    path.write_text(json.dumps(doc))
    sc = load_scene(str(path), width=64, height=36)
    assert list(sc.cameras) == ["view", "side"]
    np.testing.assert_allclose(sc.camera.position, [0, 3, 8])
    assert "camera 'top' skipped: type 'orthographic', only perspective cameras are modelled" in sc.notes
    assert "camera: view (the file's first of 2 perspective: view, side)" in sc.notes
    picked = build_scene(SceneSpec(scene=str(path), camera="side", width=64, height=36))
    np.testing.assert_allclose(picked.camera.position, [4, 2, 0])
    with pytest.raises(SceneError, match=r"--camera 'top'.*\(named: view, side\)"):
        build_scene(SceneSpec(scene=str(path), camera="top", width=64, height=36))


def test_an_orthographic_first_camera_leaves_the_next_the_default(tmp_path):
    sc = load_scene(str(_room(tmp_path / "ortho.gltf", orthographic=True)), width=64, height=36)
    assert list(sc.cameras) == ["camera1"]  # named as in the file, the skipped one counted
    np.testing.assert_allclose(sc.camera.position, [4, 2, 0])


def test_punctual_lights_keep_their_intensity_and_range_is_the_cut_off(tmp_path):
    sc = load_scene(str(_room(tmp_path / "lit_room.gltf")))
    np.testing.assert_allclose(sc.lights.intensity, [20, 30, 40])
    np.testing.assert_allclose(sc.lights.color[0], [1, 0.8, 0.6])
    np.testing.assert_allclose(sc.lights.radius(PAPER_TAU), [6, 8, 10])
    line = "lights: 3 from lit_room.gltf (KHR_lights_punctual): intensity kept (candela) and colour, " \
           "range -> windowed cut-off radius 6 / 8 / 10"
    assert line in sc.notes


def test_generated_items_say_they_replace_the_scenes_own(tmp_path):
    path = str(_room(tmp_path / "lit_room.gltf"))
    sc = build_scene(SceneSpec(scene=path, lights=5, width=64, height=36))
    assert len(sc.lights) == 5
    assert "lights: --lights 5 generated, replacing the scene's own 3" in sc.notes
    assert not any("KHR_lights_punctual" in n for n in sc.notes)  # the file's lights are gone
    kept = build_scene(SceneSpec(scene=path, width=64, height=36))
    assert not any("replacing" in n for n in kept.notes)


def test_scenes_in_the_scene_folders_are_names(tmp_path, monkeypatch, capsys):
    _room(tmp_path / "scenes" / "room" / "room.gltf")
    _room(tmp_path / "scenes" / "bare.gltf", cameras=False, lights=False)
    monkeypatch.setenv("DECALBENCH_SCENES", str(tmp_path / "scenes"))
    monkeypatch.setattr(catalog, "shared_scene_dir", lambda: None)  # no shared scenes
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))  # no scene this user fetched
    assert found_scenes() == {"bare": tmp_path / "scenes" / "bare.gltf", "room": tmp_path / "scenes" / "room" / "room.gltf"}
    sc = load_scene("room")
    assert sc.name == "room" and len(sc.lights) == 3
    with pytest.raises(SceneError, match=r"nor a scene found beside the repository \(bare, room\)"):
        load_scene("nosuch")
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.startswith("room "))
    assert row.split()[:2] == ["room", "2"] and "view, camera1" in row and "+y" in row
    assert "floor" in out  # the built-in ones too


def test_the_folders_decalbench_scenes_lists_come_before_the_shared_one(tmp_path, monkeypatch, capsys):
    from harness import paths
    shared, mine, more = tmp_path / "shared" / "scenes", tmp_path / "mine", tmp_path / "more"
    for folder, names in ((shared, ("zdm9", "both")), (mine, ("room", "both")), (more, ("extra",))):
        for name in names:
            _room(folder / name / f"{name}.gltf", cameras=False, lights=False)
    (tmp_path / "file.txt").write_text("not a folder")
    monkeypatch.setattr(paths, "repository", lambda: tmp_path / "checkout")  # ../shared/scenes is `shared`
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("DECALBENCH_SCENES", os.pathsep.join(map(str, [mine, more, ""])))
    found = found_scenes()
    assert found == {"room": mine / "room" / "room.gltf", "both": mine / "both" / "both.gltf",  # the user's first
                     "extra": more / "extra" / "extra.gltf", "zdm9": shared / "zdm9" / "zdm9.gltf"}
    assert catalog.scene_dirs() == [mine, more, shared, tmp_path / "xdg" / "decalbench" / "fetched-scenes"]
    monkeypatch.setenv("DECALBENCH_SCENES", str(shared))  # as set before it added to the shared folder
    assert catalog.scene_dirs() == [shared, tmp_path / "xdg" / "decalbench" / "fetched-scenes"]
    with pytest.raises(SystemExit):
        main(["scenes", "--help"])
    assert "$DECALBENCH_SCENES lists" in " ".join(capsys.readouterr().out.split())


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared scenes are not beside the repository "
                                                "(test_scenes_in_the_scene_folders_are_names covers the catalog)")
def test_the_shared_scenes_are_names(monkeypatch):
    monkeypatch.delenv("DECALBENCH_SCENES", raising=False)
    found = found_scenes()
    assert {"zdm2", "steelribs", "sponza"} <= set(found)
    assert found["zdm2"] == SHARED / "zdm2" / "zdm2.glb"  # the glTF before the OBJ


def test_a_second_build_takes_viewpoint_and_scale_from_the_cache(ctx, tmp_path, monkeypatch):
    import harness.placement as placement
    import harness.viewpoint as viewpoint
    monkeypatch.setenv("DECALBENCH_SCENE_CACHE", str(tmp_path / "cache"))
    path = _room(tmp_path / "bare.gltf", cameras=False, lights=False)
    spec = SceneSpec(scene=str(path), decals=8, width=64, height=36)
    first = build_scene(spec, ctx)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2  # the framing entry and the file's facts

    def recomputed(*a, **k):
        raise AssertionError("computed again although cached")
    monkeypatch.setattr(viewpoint, "choose_viewpoint", recomputed)
    monkeypatch.setattr(placement, "calibrated_scale", recomputed)
    second = build_scene(spec, ctx)
    np.testing.assert_allclose(second.camera.position, first.camera.position)
    np.testing.assert_allclose(second.camera.target, first.camera.target)
    assert second.scale == first.scale
    assert any(n.startswith("framing: camera and scale from the scene cache") for n in second.notes)
    # another file content is another key: computed again
    path.write_text(path.read_text().replace('"min": [-5, 0, -5]', '"min": [-5.0, 0, -5]'))
    with pytest.raises(AssertionError, match="computed again"):
        build_scene(spec, ctx)
