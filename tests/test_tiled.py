"""tiled-2.5d (Harada et al. 2012, Forward+ with 2.5D culling), decals and lights, against the
brute-force reference.

Tolerances, as for clustered: with no list overflow the image agrees with brute force's on the
same shading path by the suite's rule (harness.metrics.agrees) and, tighter, within max_abs <=
1/255 on display values; the lists are in ascending index, so `ordered` is in practice
bit-identical. True-overlap counters (decals cnt.y, lights cnt.w) equal brute force's exactly, per
pixel: a tile list is a subset of all items, so a miss of the conservative culling shows up there.
That holds on the forward and visibility-buffer paths too, where the cull reads the depth buffer
instead of the G-buffer positions (d16 and d24s8 included: coarser depths, looser bounds). The
lists are read back and checked against a float64 re-derivation of each tile's depth bounds and
2.5D mask: they hold every true overlap, and no item whose view-depth extent misses the tile's
occupied depth slices (one slice of slack for rounding).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import render
from harness.metrics import agrees, image_error
from harness.render.frame import FrameConfig, Renderer
from harness.scene import builtin_scene, scatter_decals, with_decals
from harness.workload import SceneSpec, build_scene
from techniques import get
from techniques.base import SceneSize, TechniqueError
from test_clustered import (DECAL_SCENES, LIGHT_SCENES, lights_arena, lights_floor, scene_overlapping,
                            scene_rotated)

W, H = 128, 72
TOL = 1 / 255
NAME = "tiled-2.5d"
DEPTH_PATHS = ("forward", "visibility-buffer")  # the cull reads the depth buffer there
MODES = [("decals", {"blend": "ordered"}), ("decals", {"blend": "layered-wboit"}),
         ("lights", {"falloff": "windowed"}), ("lights", {"falloff": "paper"})]
SHARED = Path(__file__).resolve().parents[2] / "shared" / "scenes"
ZDM2, SPONZA_GLB = SHARED / "zdm2" / "zdm2.glb", SHARED / "sponza" / "sponza.glb"
SPONZA = Path(__file__).resolve().parents[1] / "scenes" / "sponza.toml"


def _equals_brute_force(ctx, scene, kind, params=None, **cfg):
    """tiled-2.5d `kind` against brute force on `scene` (both on cfg's shading path): nothing
    dropped, the image agreeing and within TOL, the per-pixel true overlaps equal; (totals, brute
    force's totals)."""
    one, other = kind[:-1], {"decals": "lights", "lights": "decals"}[kind]
    ref, tref, cref = render(ctx, scene, **{kind: "brute-force", other: "none"}, counters=True, **cfg)
    img, tot, cnt = render(ctx, scene, **{kind: NAME, other: "none", f"{one}_params": params or {}},
                           counters=True, **cfg)
    assert tot[f"{kind}_dropped"] == 0 and tot[f"{kind}_overflow_tiles"] == 0
    assert tref[f"{one}_overlaps"] > 0
    err = image_error(img, ref)
    assert agrees(err, img.shape[0] * img.shape[1]) and err["max_abs"] <= TOL, err
    channel = {"decals": 1, "lights": 3}[kind]
    np.testing.assert_array_equal(cnt[..., channel], cref[..., channel])
    assert np.all(cnt[..., channel - 1] >= cnt[..., channel])  # candidates hold the overlaps
    return tot, tref


@pytest.mark.parametrize("blend", ["ordered", "layered-wboit"])
@pytest.mark.parametrize("which", list(DECAL_SCENES))
def test_decals_equal_brute_force(ctx, which, blend):
    tot, tref = _equals_brute_force(ctx, DECAL_SCENES[which](), "decals", blend=blend)
    assert tot["decal_candidates"] < tref["decal_candidates"] / 4


@pytest.mark.parametrize("which,falloff", [("floor", "windowed"), ("arena", "windowed"), ("camera-inside", "windowed"),
                                           ("camera-inside", "paper"), ("arena", "paper")])
def test_lights_equal_brute_force(ctx, which, falloff):
    tot, tref = _equals_brute_force(ctx, LIGHT_SCENES[which](), "lights", falloff=falloff)
    assert tot["light_candidates"] < tref["light_candidates"]


@pytest.mark.parametrize("kind,mode", MODES)
@pytest.mark.parametrize("path", DEPTH_PATHS)
def test_depth_buffer_paths_equal_brute_force(ctx, path, kind, mode):
    scene = scene_rotated() if kind == "decals" else lights_floor()
    tot, tref = _equals_brute_force(ctx, scene, kind, shading=path, **mode)
    cull = 4 if kind == "decals" else 1  # what the deferred tests ask of these scenes
    assert tot[f"{kind[:-1]}_candidates"] < tref[f"{kind[:-1]}_candidates"] / cull


@pytest.mark.parametrize("path", DEPTH_PATHS)
def test_depth_buffer_bounds_as_tight_as_the_gbuffers(ctx, path):
    """The depth buffer's bounds at d32 cull (nearly) what the G-buffer positions cull: its slack
    is a few float ulps, not a wider range or a lost mask."""
    scene = scene_rotated()
    _, deferred, _ = render(ctx, scene, decals=NAME, lights="none", counters=True)
    _, tot, _ = render(ctx, scene, decals=NAME, lights="none", counters=True, shading=path)
    assert deferred["decal_candidates"] <= tot["decal_candidates"] <= 1.02 * deferred["decal_candidates"]


@pytest.mark.parametrize("path,depth_format", [("forward", "d16"), ("visibility-buffer", "d24s8")])
@pytest.mark.parametrize("kind", ["decals", "lights"])
def test_coarse_depth_formats_stay_conservative(ctx, kind, path, depth_format):
    scene = scene_rotated() if kind == "decals" else lights_arena()
    _equals_brute_force(ctx, scene, kind, shading=path, depth_format=depth_format,
                        **({"blend": "ordered"} if kind == "decals" else {"falloff": "windowed"}))


@pytest.mark.parametrize("tile", [1, 8, 37])  # 37: a tile of more pixels than the workgroup's 256 invocations
def test_other_tile_sizes(ctx, tile):
    _equals_brute_force(ctx, scene_rotated(), "decals", {"tile": tile}, blend="ordered")


def _tiles_of(ctx, scene, kind, **cfg):
    """One frame; (lists structure's counts, lists, G-buffer positions, packed order, camera)."""
    fc = FrameConfig(**{"decals": "none", "lights": "none", kind: NAME}, **cfg)
    with Renderer(ctx, scene, fc) as r:
        r.render(1)
        s = r.techniques[kind].structure
        return s, s.tile_counts().astype(np.int64), s.tile_lists().astype(np.int64), r.gbuffer[3].read(), r


def _tile_depths(pos, tile, fwd, tiles_x, tiles_y):
    """Per tile (float64): zmin, zmax and the 2.5D mask of its geometry pixels, and each geometry
    pixel's (y, x, tile, z)."""
    ys, xs = np.nonzero(pos[..., 3] != 0)
    z = pos[ys, xs, :3].astype(np.float64) @ fwd
    t = (ys // tile) * tiles_x + xs // tile
    n = tiles_x * tiles_y
    zmin, zmax = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(zmin, t, z)
    np.maximum.at(zmax, t, z)
    scale = 32.0 / np.maximum(zmax - zmin, 1e-30)
    s = np.clip(np.floor((z - zmin[t]) * scale[t]), 0, 31).astype(np.int64)
    mask = np.zeros(n, np.int64)
    np.bitwise_or.at(mask, t, np.left_shift(1, s))
    return zmin, zmax, scale, mask, (ys, xs, t, z)


@pytest.mark.parametrize("kind", ["decals", "lights"])
def test_lists_ascending_conservative_and_masked(ctx, kind):
    scene = scene_rotated() if kind == "decals" else lights_arena()
    s, counts, lists, pos, r = _tiles_of(ctx, scene, kind, falloff="windowed")
    cam = scene.camera
    counts, lists = counts.reshape(-1), lists.reshape(s.num_tiles, s.capacity)
    assert 0 < counts.max() <= s.capacity
    j = np.arange(s.capacity)
    stored = j[None, :] < counts[:, None]
    assert np.all((lists[:, 1:] > lists[:, :-1])[stored[:, 1:]])  # ascending: blend order
    n_items = len(scene.decals) if kind == "decals" else len(scene.lights)
    member = np.zeros((s.num_tiles, n_items), bool)
    rows = np.broadcast_to(np.arange(s.num_tiles)[:, None], lists.shape)
    member[rows[stored], lists[stored]] = True

    fwd = cam.view_rotation()[2].astype(np.float64)
    zmin, zmax, scale, mask, (ys, xs, t, _) = _tile_depths(pos, s.tile, fwd, s.tiles_x, s.tiles_y)
    p = pos[ys, xs, :3].astype(np.float64)
    if kind == "decals":
        hit = scene.decals.contains(p + cam.position)[:, r.decal_order]  # columns in packed order
        d = scene.decals
        centre = (d.center[r.decal_order] - cam.position).astype(np.float64)
        axes = d.rotation[r.decal_order].astype(np.float64)                  # columns: local axes
        fwd_ = cam.view_rotation()[2].astype(np.float64)
        radius = np.sum(np.abs(fwd_ @ axes) * d.half_extents[r.decal_order], axis=1)  # extent along the view axis
    else:
        lp = r.lights_np["pos_radius"].astype(np.float64)
        hit = np.sum((p[:, None, :] - lp[None, :, :3]) ** 2, -1) <= lp[None, :, 3] ** 2
        centre, radius = lp[:, :3], lp[:, 3]
    assert hit.sum() > 100
    assert np.all(member[t][hit])  # every true overlap is in its pixel's tile list

    # the lists hold nothing whose view-depth extent misses the tile's depth bounds or occupied slices
    zc = centre @ fwd
    grow = 1e-3 * (radius + np.linalg.norm(centre, axis=1)) + 1e-6
    lo, hi = zc - radius - grow, zc + radius + grow                          # (items,)
    valid = np.isfinite(zmin)
    in_bounds = (hi[None, :] >= zmin[:, None]) & (lo[None, :] <= zmax[:, None]) & valid[:, None]
    with np.errstate(invalid="ignore", over="ignore"):
        s0 = np.clip(np.floor((lo[None, :] - zmin[:, None]) * scale[:, None]), 0, 31)
        s1 = np.clip(np.floor((hi[None, :] - zmin[:, None]) * scale[:, None]), 0, 31)
    s0 = np.where(valid[:, None], s0, 0).astype(np.int64)
    s1 = np.where(valid[:, None], s1, 31).astype(np.int64)
    span = np.left_shift(np.int64(1), s1 + 1) - np.left_shift(np.int64(1), s0)
    loose = mask | (mask << 1) | (mask >> 1)                                # a slice of slack each way
    in_mask = (span & loose[:, None]) != 0
    assert not np.any(member & ~(in_bounds & in_mask))
    # and the mask does cull here: items inside a tile's depth bounds but in none of its slices
    assert np.sum(in_bounds & ~in_mask) > 0


def test_overflow_is_counted_and_differs(ctx):
    scene = scene_overlapping()
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="none")
    s, full, _, _, _ = _tiles_of(ctx, scene, "decals")
    with Renderer(ctx, scene, FrameConfig(decals=NAME, lights="none", counters=True,
                                          decal_params={"capacity": 2})) as r:
        r.render(1)
        tot, img = r.counter_totals(), r.image()
        counts = r.techniques["decals"].structure.tile_counts().astype(np.int64)
    np.testing.assert_array_equal(counts, full)  # counts keep counting past capacity
    assert tot["decals_dropped"] == int(np.maximum(counts - 2, 0).sum()) > 0
    assert tot["decals_overflow_tiles"] == int((counts > 2).sum()) > 0
    assert tot["decal_candidates"] <= 2 * W * H
    assert image_error(img, ref)["max_abs"] > TOL


@pytest.mark.parametrize("kind", ["decals", "lights"])
def test_refusals_before_anything_is_built(ctx, kind):
    cls = get(kind, NAME)
    assert cls.capabilities["reflections"] is False
    for path in ("deferred", *DEPTH_PATHS):
        assert cls.supports({"shading": path}, ctx.info, SceneSize(W, H, 10, 10)) is None
    limit = int(ctx.info.limits["max_storage_buffer_range"])
    big = {f"{kind[:-1]}_params": {"capacity": 1 << 20, "tile": 1}}
    why = cls.supports(big, ctx.info, SceneSize(4096, 4096, 10, 10))
    assert why is not None and "capacity" in why and str(limit) in why
    if kind == "lights":
        assert "physical" in cls.supports({"falloff": "physical"}, ctx.info)
    with pytest.raises(TechniqueError, match="capacity"):
        Renderer(ctx, lights_arena(), FrameConfig(**{kind: NAME, f"{kind[:-1]}_params": {"capacity": 0}}))


def _real_scene(ctx, path, **spec):
    return build_scene(SceneSpec(scene=str(path), width=W, height=H, **spec), ctx)


@pytest.fixture(scope="module")
def zdm2(ctx):
    if not ZDM2.exists():
        pytest.skip("shared/scenes/zdm2 is not present beside the repository")
    return _real_scene(ctx, ZDM2, decals=200, decal_size=2.0, layers=3, lights=200, light_intensity=2.0,
                       light_height=1.0)


@pytest.mark.parametrize("kind,mode", MODES)
@pytest.mark.parametrize("path", ["deferred", *DEPTH_PATHS])
def test_zdm2_equals_brute_force(ctx, zdm2, path, kind, mode):
    _equals_brute_force(ctx, zdm2, kind, shading=path, **mode)


@pytest.mark.skipif(not SPONZA_GLB.exists(), reason="shared/scenes/sponza is not present beside the repository")
@pytest.mark.parametrize("kind,mode", [("decals", {"blend": "ordered"}), ("lights", {"falloff": "windowed"})])
def test_sponza_equals_brute_force(ctx, kind, mode):
    scene = _real_scene(ctx, SPONZA, camera="nave", decals=300, layers=2, lights=300, light_intensity=0.3)
    _equals_brute_force(ctx, scene, kind, **mode)


def test_floor_many_decals_equal_brute_force(ctx):
    s = builtin_scene("floor", width=W, height=H)
    scene = with_decals(s, scatter_decals(s, 1500, size=0.4, seed=11))
    tot, tref = _equals_brute_force(ctx, scene, "decals", {"capacity": 1024}, blend="ordered")
    assert tot["decal_candidates"] < tref["decal_candidates"] / 20


def test_param_of_a_dotted_technique_name():
    from harness.config import parse_params
    assert parse_params(["decals.tiled-2.5d.capacity=512", "lights.tiled-2.5d.tile=8"]) == {
        ("decals", NAME): {"capacity": 512}, ("lights", NAME): {"tile": 8}}
    with pytest.raises(ValueError, match="capacity"):
        parse_params(["decals.tiled-2.5d.capacity=0"])
