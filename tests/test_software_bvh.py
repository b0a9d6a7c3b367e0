"""software-bvh decals and lights against the brute-force reference, on the built-in floor, on
zdm2 and on Sponza (when the shared scenes are beside the repository); its tree and counters.

Images must agree within the suite's tolerance (harness.metrics.agrees). True overlaps are
compared exactly, pixel by pixel: both sides run the same exact test on the same float32 data, so
a tree that lost an item shows as a missing overlap even where the image hides it."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from conftest import render
from harness.metrics import agrees, image_error
from harness.scene import builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
from harness.render.frame import FrameConfig, Renderer
from harness.workload import SceneSpec, build_scene
from techniques.software_bvh import level_sizes

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "scenes"
W, H = 128, 72


def floor_scene(n_decals=300, n_lights=60, seed=1):
    s = builtin_scene("floor", width=W, height=H)
    s = with_decals(s, scatter_decals(s, n_decals, size=1.5, layers=3, seed=seed))
    return with_lights(s, scatter_lights(s, n_lights, height=0.3, intensity=0.3, seed=seed + 1))


def _check(ctx, scene, blend="layered-wboit", falloff="windowed", **params):
    ref, rc, rcnt = render(ctx, scene, decals="brute-force", lights="brute-force", blend=blend, falloff=falloff)
    img, c, cnt = render(ctx, scene, decals="software-bvh", lights="software-bvh", blend=blend, falloff=falloff,
                         decal_params=params)
    if blend == "ordered":  # a k-buffer that dropped hits differs by design (tested below)
        assert c["decals_kbuffer_overflow_pixels"] == 0, f"k = {params['k']} is too small for the scene"
    e = image_error(img, ref)
    assert agrees(e, img.shape[0] * img.shape[1]), e
    assert rc["decal_overlaps"] > 0 and rc["light_overlaps"] > 0, "the scene must have decals and lights on screen"
    for k in (1, 3):  # decal overlaps, lights applied: every one found
        np.testing.assert_array_equal(cnt[..., k], rcnt[..., k])
    assert np.all(cnt[..., 0] >= cnt[..., 1]) and np.all(cnt[..., 2] >= cnt[..., 3])
    return c, rc


@pytest.mark.parametrize("blend", ["layered-wboit", "ordered"])
@pytest.mark.parametrize("falloff", ["paper", "windowed"])
def test_floor_matches_brute_force(ctx, blend, falloff):
    c, rc = _check(ctx, floor_scene(), blend, falloff, k=32)
    # far fewer candidates than brute force's every item at every pixel
    assert c["decal_candidates"] < rc["decal_candidates"] / 10
    assert c["light_candidates"] < rc["light_candidates"] / 5
    assert c["decals_nodes_visited"] > c["decal_candidates"] and c["lights_nodes_visited"] > c["light_candidates"]


@pytest.mark.parametrize("path", ["forward", "visibility-buffer"])
def test_shading_paths_match_brute_force(ctx, path):
    s = floor_scene(n_decals=80, n_lights=30)
    ref, _, rcnt = render(ctx, s, decals="brute-force", lights="brute-force", blend="ordered")
    img, _, cnt = render(ctx, s, decals="software-bvh", lights="software-bvh", blend="ordered", shading=path,
                         decal_params={"k": 32})
    assert agrees(image_error(img, ref), W * H)
    np.testing.assert_array_equal(cnt[..., [1, 3]], rcnt[..., [1, 3]])


def test_finds_decals_and_lights_at_reflection_hits(ctx):
    """The paint and the light seen only in the mirror (test_shading_paths' scene) are found at
    the reflection hits, as brute force finds them."""
    from test_shading_paths import MAX_ABS, mirror_scene, run
    if not ctx.info.has("ray_query"):
        pytest.skip("reflections need ray queries")
    s = mirror_scene(lights=True)
    ref, _, mask, _ = run(ctx, s, reflections=True)
    bare, *_ = run(ctx, mirror_scene(with_paint=False, lights=True), reflections=True)
    img, _, m, _ = run(ctx, s, decals="software-bvh", lights="software-bvh", reflections=True)
    assert image_error(ref, bare, mask)["max_abs"] > 0.1, "the mirror must show the paint"
    e = image_error(img, ref)
    assert e["max_abs"] <= MAX_ABS and e["bad_pixels"] <= 2, e


def test_small_kbuffer_drops_hits_and_says_so(ctx):
    s = floor_scene()
    _, _, rcnt = render(ctx, s, decals="brute-force", lights="none", blend="ordered")
    _, c, _ = render(ctx, s, decals="software-bvh", lights="none", blend="ordered", decal_params={"k": 1})
    stacked = rcnt[..., 1] > 1
    assert stacked.any()
    assert c["decals_kbuffer_overflow_pixels"] == int(stacked.sum())
    assert c["decals_kbuffer_dropped"] == int((rcnt[..., 1][stacked] - 1).sum())


def test_far_from_origin_and_degenerate_boxes(ctx):
    """Boxes of almost no size along an axis, and a cluster of items 1e5 units from the origin with one at
    the origin: the Morton grid is then far coarser than the items (most share a code), which
    must only loosen the tree, never lose an item."""
    s = floor_scene(n_decals=200, n_lights=40, seed=5)
    d = s.decals
    he = d.half_extents.copy()
    he[::3, 2] = 1e-6  # flat boxes: the thinnest a scene takes
    he[1::7, 0] = 1e-6
    centre = d.center.copy()
    centre[-1] += np.float32(1e5)  # one far item stretches the code grid over 1e5 units
    s = with_decals(s, dataclasses.replace(d, center=centre, half_extents=he))
    pos = s.lights.position.copy()
    pos[-1] -= np.float32(1e5)
    s = with_lights(s, dataclasses.replace(s.lights, position=pos))
    for blend in ("layered-wboit", "ordered"):
        _check(ctx, s, blend, k=32)


def test_counts_and_empty_kinds(ctx):
    assert level_sizes(0) == [0] and level_sizes(1) == [1] and level_sizes(5) == [5, 3, 2, 1]
    s = floor_scene(n_decals=1, n_lights=0)
    ref, rc, _ = render(ctx, s, decals="brute-force", lights="brute-force")
    img, c, _ = render(ctx, s, decals="software-bvh", lights="software-bvh")
    assert agrees(image_error(img, ref), W * H) and c["decal_overlaps"] == rc["decal_overlaps"] > 0


@pytest.mark.skipif(not (SHARED / "zdm2" / "zdm2.glb").exists(), reason="shared zdm2 not beside the repository")
def test_zdm2_matches_brute_force(ctx):
    s = build_scene(SceneSpec(scene="zdm2", decals=2000, lights=300, width=W, height=H), ctx)
    for blend in ("layered-wboit", "ordered"):
        _check(ctx, s, blend, k=64)


@pytest.mark.skipif(not (SHARED / "sponza" / "sponza.glb").exists(), reason="shared Sponza not beside the repository")
def test_sponza_matches_brute_force(ctx):
    s = build_scene(SceneSpec(scene=str(REPO / "scenes" / "sponza.toml"), camera="nave", decals=2000, lights=500,
                              width=W, height=H), ctx)
    for blend in ("layered-wboit", "ordered"):
        _check(ctx, s, blend, k=64)


@pytest.mark.parametrize("kind", ["decals", "lights"])
def test_refit_finds_what_a_rebuild_finds(ctx, kind):
    moving = build_scene(SceneSpec(decals=300, lights=200, width=W, height=H, moving=0.5, spawn_per_frame=4,
                                   travel=2.0), ctx)
    out = {}
    for update in ("rebuild", "refit"):
        cfg = FrameConfig(**{kind: "software-bvh", f"{kind[:-1]}_params": {"update": update}}, blend="layered-wboit")
        with Renderer(ctx, moving, cfg) as r:
            times = r.render(12)
            out[update] = (r.counter_totals(), r.image())
        assert (f"frame/{kind}/sort" in times[-1]) == (update == "rebuild")
        assert f"frame/{kind}/{'refit' if update == 'refit' else 'build'}" in times[-1]
    (a, ia), (b, ib) = out["rebuild"], out["refit"]
    for k in (f"{kind[:-1]}_candidates", f"{kind[:-1]}_overlaps"):  # a leaf is one item's box either way
        assert a[k] == b[k] > 0, k
    assert np.abs(ia - ib).max() < 1e-5


def test_rebuild_every_k_frames(ctx):
    moving = build_scene(SceneSpec(decals=100, width=W, height=H, moving=0.5), ctx)
    cfg = FrameConfig(decals="software-bvh", decal_params={"update": "refit", "rebuild_every": 4})
    with Renderer(ctx, moving, cfg) as r:
        sorts = ["frame/decals/sort" in t for t in r.render(8)]
    assert sorts == [f % 4 == 0 for f in range(1, 9)]


def test_refused_before_anything_is_allocated(ctx, monkeypatch):
    import techniques
    from techniques.base import SceneSize
    from techniques.gpu_sort import MAX_KEYS
    cls = techniques.get("lights", "software-bvh")
    small = SceneSize(64, 64, lights=1000)
    assert cls.supports({}, ctx.info, small) is None
    assert "radix sort" in cls.supports({}, ctx.info, SceneSize(64, 64, lights=MAX_KEYS + 1))
    monkeypatch.setitem(ctx.info.limits, "max_storage_buffer_range", 1000)
    assert "storage buffer range" in cls.supports({}, ctx.info, small)
    monkeypatch.setitem(ctx.info.limits, "max_compute_work_group_count_x", 8)
    r = cls.supports({}, ctx.info, small)
    assert "maxComputeWorkGroupCount" in r and r.device
    before = ctx.live_resources
    with pytest.raises(Exception, match="maxComputeWorkGroupCount"):
        Renderer(ctx, floor_scene(n_decals=0, n_lights=1000), FrameConfig(lights="software-bvh"))
    assert ctx.live_resources == before
