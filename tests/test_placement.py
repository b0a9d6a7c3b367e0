"""Placement on what the camera sees (harness.placement through harness.workload.build_scene): no
item lands behind a wall, loaded levels get a viewpoint and a scale at which their items carry
about the work they carry on the built-in floor, placement is deterministic, and a view with no
surface is one clear error."""
from pathlib import Path

import numpy as np
import pytest

from harness.measure import one_frame
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError

from decal_coverage import covering_fraction

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "scenes"
ZDM2 = SHARED / "zdm2" / "zdm2.glb"
W, H = 160, 90


def _spec(scene, **kw):
    return SceneSpec(scene=str(scene), width=W, height=H, **kw)


def _work_per_decal(ctx, scene):
    res = one_frame(ctx, scene, decals="brute-force", lights="none")
    return res.counters["decal_overlaps"] / len(scene.decals)


def _levels():
    out = ["arena"]
    if ZDM2.exists():
        out.append(ZDM2)
    return out


@pytest.mark.parametrize("scene", _levels(), ids=lambda s: Path(str(s)).stem)
def test_decals_land_where_the_camera_sees_them(ctx, scene):
    # pixel placement (the default for loaded meshes): every decal covers a pixel it landed on;
    # area placement on the built-in scenes puts many far decals below a pixel (grazing floor)
    sc = build_scene(_spec(scene, decals=400, seed=3, placement="pixels"), ctx)
    assert covering_fraction(ctx, sc) >= 0.95
    area = build_scene(_spec("floor", decals=400, seed=3, placement="area"), ctx)
    assert covering_fraction(ctx, area) < 0.95


@pytest.mark.skipif(not ZDM2.exists(), reason="shared scene data missing: no zdm2.glb in ../shared/scenes/zdm2")
def test_a_level_carries_the_work_of_the_floor(ctx):
    floor = _work_per_decal(ctx, build_scene(_spec("floor", decals=1000), ctx))
    for scene in ("arena", ZDM2):
        work = _work_per_decal(ctx, build_scene(_spec(scene, decals=1000), ctx))
        assert floor / 3 <= work <= floor * 3, (scene, work, floor)


def test_without_occlusion_test_decals_hide_behind_the_floor_scene_objects(ctx):
    # The frustum-only placement (no context) puts some decals behind the floor scene's objects;
    # visible placement puts none there (the old behaviour and the reason for the new one).
    blind = build_scene(_spec("floor", decals=2000))
    seen = build_scene(_spec("floor", decals=2000, placement="area"), ctx)
    assert covering_fraction(ctx, seen) > covering_fraction(ctx, blind)
    assert _work_per_decal(ctx, seen) > _work_per_decal(ctx, blind)


def test_placement_is_deterministic(ctx):
    a = build_scene(_spec("arena", decals=300, lights=200, seed=5), ctx)
    b = build_scene(_spec("arena", decals=300, lights=200, seed=5), ctx)
    assert np.array_equal(a.decals.center, b.decals.center)
    assert np.array_equal(a.lights.position, b.lights.position)
    c = build_scene(_spec("arena", decals=300, seed=6), ctx)
    assert not np.array_equal(a.decals.center, c.decals.center)


def test_a_view_of_no_surface_is_one_clear_error(ctx, tmp_path):
    toml = tmp_path / "sky.toml"
    toml.write_text('base = "floor"\n[camera]\nposition = [0.0, 5.0, 0.0]\ntarget = [0.0, 50.0, 0.0]\n'
                    'up = [0.0, 0.0, 1.0]\n')
    with pytest.raises(SceneError, match="sees no surface"):
        build_scene(_spec(toml, decals=10), ctx)


def test_a_declared_scale_scales_the_items(ctx, tmp_path):
    toml = tmp_path / "big.toml"
    toml.write_text('base = "floor"\nscale = 2.0\n')
    sc = build_scene(_spec(toml, decals=50, lights=50, light_height=0.1), ctx)
    assert sc.scale == 2.0
    assert np.allclose(sc.decals.half_extents[:, 0], 0.25 * 2.0)
    assert np.allclose(sc.lights.intensity, 0.05 * 4.0)


def test_named_cameras_and_camera_from_numbers(ctx, tmp_path):
    toml = tmp_path / "cams.toml"
    toml.write_text('base = "floor"\n[cameras.low]\nposition = [0.0, 0.5, 10.0]\ntarget = [0.0, 0.0, 0.0]\n'
                    '[cameras.top]\nposition = [0.0, 30.0, 0.1]\ntarget = [0.0, 0.0, 0.0]\nfov_y_deg = 50.0\n')
    low = build_scene(_spec(toml, decals=20, camera="low"), ctx)
    assert np.allclose(low.camera.position, [0.0, 0.5, 10.0])
    top = build_scene(_spec(toml, decals=20, camera="top"), ctx)
    assert np.allclose(top.camera.position, [0.0, 30.0, 0.1]) and top.camera.fov_y_deg == 50.0
    given = build_scene(_spec("floor", decals=20, camera="0,3,12:0,0,0:70"), ctx)
    assert np.allclose(given.camera.target, 0.0) and given.camera.fov_y_deg == 70.0
    # decals land where that camera sees them, not where the scene's own camera would
    assert not np.array_equal(low.decals.center, top.decals.center)
    with pytest.raises(SceneError, match=r"camera 'side'.*named: low, top"):
        build_scene(_spec(toml, decals=20, camera="side"), ctx)
    with pytest.raises(SceneError, match=r"cameras.bad"):
        bad = tmp_path / "bad.toml"
        bad.write_text('base = "floor"\n[cameras.bad]\nfov_y_deg = 40.0\nnear = -1.0\n')
        build_scene(_spec(bad, decals=5), ctx)
