"""Placement recipes a scene declares (harness.raycast): decals on camera-ray hits, oriented to
the hit surface, and lights uniformly in a box, deterministic for a seed. Checked on a small
TOML scene built here (over the built-in arena) and, when the shared data is there, on Sponza."""
from pathlib import Path

import numpy as np
import pytest

from harness.placement import View, visibility_test
from harness.workload import SceneSpec, build_scene
from harness.scene import SceneError, load_scene
from harness.scene.scatter import box_lights

REPO = Path(__file__).resolve().parents[1]
SPONZA = REPO / "scenes" / "sponza.toml"
SPONZA_GLB = REPO.parent / "shared" / "scenes" / "sponza" / "sponza.glb"
EXTENTS = [0.45, 0.3, 0.06]
BOX = [[-3.0, 0.5, -2.0], [3.0, 2.5, 4.0]]
W, H = 160, 90


def _arena_toml(tmp_path, extra=""):
    p = tmp_path / "arena-ikkala.toml"
    p.write_text(f'base = "arena"\n[decals]\nplacement = "raycast"\nextents = {EXTENTS}\n'
                 f'[lights]\nbox = {BOX}\nintensity = 0.01\n{extra}')
    return p


def _containing_triangles(scene, points, tol):
    """For each point, the face normals of the triangles it lies on (within tol of the plane,
    inside the triangle): found by brute force over all triangles, independently of placement."""
    a, b, c = scene.geometry.triangle_vertices()
    n = np.cross(b - a, c - a)
    area2 = np.linalg.norm(n, axis=1)
    good = area2 > 1e-12
    a, b, c, n, area2 = a[good], b[good], c[good], n[good] / area2[good, None], area2[good]
    out = []
    for p in points:
        d = np.einsum("ij,ij->i", p - a, n)
        near = np.abs(d) < tol
        q = p - d[near, None] * n[near]
        aa, bb, cc, nn = a[near], b[near], c[near], n[near]
        # barycentric signs: the projected point is inside when all three sub-areas agree
        s0 = np.einsum("ij,ij->i", np.cross(bb - aa, q - aa), nn)
        s1 = np.einsum("ij,ij->i", np.cross(cc - bb, q - bb), nn)
        s2 = np.einsum("ij,ij->i", np.cross(aa - cc, q - cc), nn)
        e = -tol * area2[near]
        inside = (s0 >= e) & (s1 >= e) & (s2 >= e)
        out.append(nn[inside])
    return out


def _check_decals(ctx, scene, n_check):
    d = scene.decals
    assert np.allclose(2 * d.half_extents, EXTENTS, atol=1e-6)
    cam = scene.camera
    pick = np.random.default_rng(1).choice(len(d), min(n_check, len(d)), replace=False)
    centres = d.center[pick]
    axes = d.rotation[pick][:, :, 2].astype(np.float64)
    normals = _containing_triangles(scene, centres, tol=1e-4 * max(1.0, float(np.abs(centres).max())))
    for c, z, ns in zip(centres, axes, normals):
        assert len(ns), f"decal centre {c} lies on no triangle"
        assert np.abs(ns @ z).max() > 0.9999, f"projection axis {z} is not along a normal of {c}'s triangle"
        assert z @ (cam.position - c) > 0, "projection axis faces away from the camera"
    visible = visibility_test(View.render(ctx, scene), cam)
    assert visible(centres).mean() >= 0.99


def test_raycast_decals_lie_on_visible_surface_along_its_normal(ctx, tmp_path):
    sc = build_scene(SceneSpec(scene=str(_arena_toml(tmp_path)), decals=300, width=W, height=H), ctx)
    assert len(sc.decals) == 300
    _check_decals(ctx, sc, 300)
    again = build_scene(SceneSpec(scene=str(_arena_toml(tmp_path)), decals=300, width=W, height=H), ctx)
    assert np.array_equal(sc.decals.center, again.decals.center)


@pytest.mark.skipif(not SPONZA_GLB.exists(), reason="shared Sponza not beside the repository (the arena test covers it)")
def test_raycast_decals_on_sponza(ctx):
    sc = build_scene(SceneSpec(scene=str(SPONZA), camera="nave", decals=2000, width=W, height=H), ctx)
    _check_decals(ctx, sc, 60)


def test_box_lights_in_the_box_and_deterministic(tmp_path):
    sc = load_scene(str(_arena_toml(tmp_path)))
    rec = sc.placement["lights"]
    assert rec["box"] == BOX
    a = box_lights(5000, *BOX, intensity=0.01, seed=0)
    lo, hi = np.array(BOX)
    assert np.all((a.position >= lo) & (a.position <= hi))
    # uniform: every octant of the box holds about an eighth
    octant = ((a.position - lo) / (hi - lo) >= 0.5) @ np.array([1, 2, 4])
    assert np.bincount(octant, minlength=8).min() > 5000 / 8 * 0.85
    assert np.array_equal(a.position, box_lights(5000, *BOX, intensity=0.01, seed=0).position)
    assert not np.array_equal(a.position, box_lights(5000, *BOX, intensity=0.01, seed=1).position)
    assert np.array_equal(box_lights(128, *BOX, seed=0).position, a.position[:128])


def test_box_lights_through_build_scene(tmp_path):
    sc = build_scene(SceneSpec(scene=str(_arena_toml(tmp_path)), lights=1000, light_intensity=0.01, width=W,
                               height=H))
    assert np.all((sc.lights.position >= BOX[0]) & (sc.lights.position <= BOX[1]))
    assert np.allclose(sc.lights.intensity, 0.01)


def test_raycast_recipe_errors_name_the_key(tmp_path):
    with pytest.raises(SceneError, match="decals.count"):
        load_scene(str(_write(tmp_path, 'base = "arena"\n[decals]\nplacement = "raycast"\nextents = [1, 1, 1]\ncount = 5\n')))
    with pytest.raises(SceneError, match="lights.box"):
        load_scene(str(_write(tmp_path, 'base = "arena"\n[lights]\nbox = [[0, 0, 0], [1, -1, 1]]\n')))
    with pytest.raises(SceneError, match="needs a device"):
        build_scene(SceneSpec(scene=str(_arena_toml(tmp_path)), decals=10, width=W, height=H))


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p
