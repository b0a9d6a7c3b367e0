"""clustered decals and lights (Olsson et al. 2012) against the brute-force reference.

Tolerance: with no list overflow the clustered image must equal brute force's within
max_abs <= 1/255 on tone-mapped values (harness.metrics.image_error); the lists are sorted by
index, so in practice they are bit-identical. True-overlap counters (decals cnt.y, lights
cnt.w) must equal brute force's exactly, per pixel: a clustered list is a subset of all items,
so any miss of the conservative binning shows up there.
"""
import math

import numpy as np
import pytest

from conftest import render
from harness.metrics import image_error
from harness.scene import Decals, Lights, builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
from techniques.base import TechniqueError
from harness.render.frame import FrameConfig, Renderer

W, H = 128, 72
TOL = 1 / 255
BIG = {"capacity": 512}


def floor_frame(n):
    """Rotation matrices (columns = local x, y, z) lying on the floor, spun about +y."""
    rng = np.random.default_rng(7)
    a = rng.uniform(0, 2 * math.pi, n)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((n, 3, 3))
    R[:, :, 0] = np.stack([c, np.zeros(n), -s], -1)    # x
    R[:, :, 1] = np.stack([-s, np.zeros(n), -c], -1)   # y, so that x cross y = +y (world up)
    R[:, :, 2] = [0.0, 1.0, 0.0]                      # z: projection axis = floor normal
    return R


def make_decals(center, R, he, layer=None, seed=0):
    n = len(center)
    rng = np.random.default_rng(seed)
    return Decals(center=center, rotation=R.astype(np.float32), half_extents=np.asarray(he, np.float32),
                  layer=np.zeros(n, np.uint32) if layer is None else layer,
                  weight=rng.uniform(0.5, 2.0, n).astype(np.float32),
                  material=rng.integers(0, 4, n).astype(np.uint32), opacity=np.ones(n, np.float32))


def scene_axis_aligned():
    s = builtin_scene("floor", width=W, height=H)
    rng = np.random.default_rng(1)
    n = 80
    c = np.stack([rng.uniform(-3, 3, n), np.zeros(n), rng.uniform(5, 10.5, n)], -1)
    R = np.tile(np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), (n, 1, 1))  # columns x, -z, y
    he = np.tile([0.3, 0.3, 0.1], (n, 1))
    d = make_decals(c, R, he, seed=1)
    # one big box that holds the camera: it crosses the near plane
    big = make_decals(np.array([[0.0, 0.0, 11.0]]), R[:1], [[1.5, 1.5, 2.0]], seed=2)
    return with_decals(s, Decals.concat(d, big))


def scene_rotated():
    s = builtin_scene("floor", width=W, height=H)
    return with_decals(s, scatter_decals(s, 150, size=0.6, rotation_deg=45.0, seed=3))


def scene_overlapping(n=60):
    s = builtin_scene("floor", width=W, height=H)
    rng = np.random.default_rng(4)
    c = np.stack([rng.normal(0, 0.05, n), np.zeros(n), 9.0 + rng.normal(0, 0.05, n)], -1)
    he = np.tile([0.35, 0.35, 0.1], (n, 1)) * rng.uniform(0.8, 1.2, (n, 1))
    layer = rng.integers(0, 3, n).astype(np.uint32)
    return with_decals(s, make_decals(c, floor_frame(n), he, layer=layer, seed=5))


DECAL_SCENES = {"axis-aligned": scene_axis_aligned, "rotated-45": scene_rotated, "overlapping-60x3": scene_overlapping}


@pytest.mark.parametrize("blend", ["ordered", "layered-wboit"])
@pytest.mark.parametrize("which", list(DECAL_SCENES))
def test_decals_equal_brute_force(ctx, which, blend):
    tot, tref = _equals_brute_force(ctx, DECAL_SCENES[which](), "decals", blend=blend)
    # the grid culls: far fewer candidates than brute force's every-decal-everywhere
    assert tot["decal_candidates"] < tref["decal_candidates"] / 4


def _equals_brute_force(ctx, scene, kind, **cfg):
    """Clustered `kind` against brute force on `scene`: nothing dropped, the image within TOL,
    every true overlap applied once and the per-pixel overlap counts equal; (totals, brute
    force's totals)."""
    one, other = kind[:-1], {"decals": "lights", "lights": "decals"}[kind]
    ref, tref, cref = render(ctx, scene, **{kind: "brute-force", other: "none"}, **cfg)
    img, tot, cnt = render(ctx, scene, **{kind: "clustered", other: "none", f"{one}_params": BIG}, **cfg)
    assert tot[f"{kind}_dropped"] == 0 and tot[f"{kind}_overflow_clusters"] == 0
    assert tref[f"{one}_overlaps"] > 0
    err = image_error(img, ref)
    assert err["max_abs"] <= TOL, err
    assert tot[f"{one}_overlaps"] == tref[f"{one}_overlaps"]   # each item applied once, none missed
    overlaps_channel = {"decals": 1, "lights": 3}[kind]
    np.testing.assert_array_equal(cnt[..., overlaps_channel], cref[..., overlaps_channel])
    return tot, tref


@pytest.mark.parametrize("params", [{"tile": 8, "slices": 5, "capacity": 256},
                                    {"tile": 32, "slices": 3, "capacity": 5000}],  # > 4096: insertion-sort path
                         ids=["tile8-slices5", "tile32-slices3-cap5000"])
def test_decals_other_grid_sizes(ctx, params):
    scene = scene_rotated()
    ref, tref, _ = render(ctx, scene, decals="brute-force", lights="none")
    img, tot, _ = render(ctx, scene, decals="clustered", lights="none", decal_params=params)
    assert tot["decals_dropped"] == 0
    assert image_error(img, ref)["max_abs"] <= TOL
    assert tot["decal_overlaps"] == tref["decal_overlaps"]


@pytest.mark.parametrize("which", ["rotated-45", "overlapping-100"])
def test_lists_sorted_and_conservative(ctx, which):
    """Read the grid back: every stored list is strictly ascending (the sort pass ran) and holds
    every decal whose box contains a G-buffer point of that cluster (numpy float64 test).
    overlapping-100 has lists longer than 64, sorted by the bitonic (shared-memory) variant."""
    scene = scene_rotated() if which == "rotated-45" else scene_overlapping(100)
    cam = scene.camera
    with Renderer(ctx, scene, FrameConfig(decals="clustered", lights="none", decal_params=BIG)) as r:
        r.render(1)
        g = r.techniques["decals"].structure
        counts = g.cluster_counts().reshape(-1).astype(np.int64)
        lists = g.lists.read(np.uint32).reshape(g.num_clusters, g.capacity).astype(np.int64)
        pos = r.gbuffer[3].read()
        order = r.decal_order
    assert counts.max() <= g.capacity and counts.sum() > 0
    assert (counts.max() > 64) == (which == "overlapping-100")
    j = np.arange(g.capacity)
    stored = j[None, :] < counts[:, None]
    asc = lists[:, 1:] > lists[:, :-1]
    assert np.all(asc[stored[:, 1:]])
    member = np.zeros((g.num_clusters, len(order)), bool)
    rows = np.broadcast_to(np.arange(g.num_clusters)[:, None], lists.shape)
    member[rows[stored], lists[stored]] = True
    # cluster of every geometry pixel, as the shader computes it
    ys, xs = np.nonzero(pos[..., 3] != 0)
    p = pos[ys, xs, :3].astype(np.float64)
    z = p @ cam.view_rotation()[2]
    k = np.clip(np.floor(np.log(np.maximum(z, 1e-30) / cam.near) * g.slices / math.log(cam.far / cam.near)),
                0, g.slices - 1).astype(np.int64)
    cl = (k * g.tiles_y + ys // g.tile) * g.tiles_x + xs // g.tile
    hit = scene.decals.contains(p + cam.position)[:, order]  # columns in packed (blend) order
    assert hit.sum() > 100
    assert np.all(member[cl][hit])


def lights_floor():
    s = builtin_scene("floor", width=W, height=H)
    return with_lights(s, scatter_lights(s, 80, height=0.1, intensity=0.05, seed=1))


def lights_arena():
    s = builtin_scene("arena", width=W, height=H)
    return with_lights(s, scatter_lights(s, 80, height=0.3, intensity=0.3, seed=2))


def lights_camera_inside():
    s = builtin_scene("floor", width=W, height=H)
    cam = s.camera
    li = scatter_lights(s, 30, height=0.1, intensity=0.05, seed=3)
    # r = sqrt(1 / tau) ~ 7.2 > distance to the camera: the camera is inside its sphere
    inside = Lights(position=(cam.position + 0.3 * cam.forward())[None], color=np.array([[1.0, 0.8, 0.6]]),
                    intensity=np.array([1.0]))
    return with_lights(s, Lights.concat(li, inside))


LIGHT_SCENES = {"floor": lights_floor, "arena": lights_arena, "camera-inside": lights_camera_inside}


@pytest.mark.parametrize("which,falloff", [("floor", "windowed"), ("arena", "windowed"), ("camera-inside", "windowed"),
                                           ("camera-inside", "paper"), ("arena", "paper")])
def test_lights_equal_brute_force(ctx, which, falloff):
    tot, tref = _equals_brute_force(ctx, LIGHT_SCENES[which](), "lights", falloff=falloff)
    assert tot["light_candidates"] < tref["light_candidates"]


def test_camera_inside_light_reaches_every_pixel(ctx):
    """The light holding the camera crosses the near plane: it must be binned conservatively."""
    scene = lights_camera_inside()
    with Renderer(ctx, scene, FrameConfig(decals="none", lights="clustered", light_params=BIG)) as r:
        r.render(1)
        cnt = r.counter_image()
        d = r.lights_np["pos_radius"][-1]
        pos = r.gbuffer[3].read()
    geo = pos[..., 3] != 0
    inside = np.sum((pos[..., :3] - d[:3]) ** 2, -1) <= d[3] ** 2
    assert (geo & inside).sum() > 100
    assert np.all(cnt[..., 3][geo & inside] >= 1)


def test_overflow_is_reported(ctx):
    scene = scene_overlapping()
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="none")
    with Renderer(ctx, scene, FrameConfig(decals="clustered", lights="none", decal_params=BIG)) as r:
        r.render(1)
        full = r.techniques["decals"].structure.cluster_counts().astype(np.int64)
        assert r.counter_totals()["decals_dropped"] == 0
    with Renderer(ctx, scene, FrameConfig(decals="clustered", lights="none", decal_params={"capacity": 2})) as r:
        r.render(1)
        tot = r.counter_totals()
        counts = r.techniques["decals"].structure.cluster_counts().astype(np.int64)
        img = r.image()
    # counts keep counting past capacity: the same as with room to spare
    np.testing.assert_array_equal(counts, full)
    assert tot["decals_dropped"] == int(np.maximum(counts - 2, 0).sum()) > 0
    assert tot["decals_overflow_clusters"] == int((counts > 2).sum()) > 0
    assert tot["decal_candidates"] <= 2 * W * H
    assert image_error(img, ref)["max_abs"] > TOL


def test_no_decals_no_lights(ctx):
    scene = builtin_scene("floor", width=W, height=H)
    scene = with_lights(with_decals(scene, Decals.empty()), Lights.empty())
    ref, _, _ = render(ctx, scene, decals="brute-force", lights="brute-force")
    img, tot, cnt = render(ctx, scene, decals="clustered", lights="clustered")
    assert image_error(img, ref)["max_abs"] == 0.0
    assert not cnt.any()
    # nothing to bin: the frame builds no grid for either kind (and says so)
    assert not any(k.startswith(("decals_", "lights_")) for k in tot)
    with Renderer(ctx, scene, FrameConfig(decals="clustered", lights="clustered")) as r:
        assert [t.name for t in r.techniques.values()] == ["none", "none"] and len(r.left_out) == 2


def test_params_and_modes_checked(ctx):
    scene = lights_floor()
    with pytest.raises(TechniqueError, match="capacity"):
        Renderer(ctx, scene, FrameConfig(decals="clustered", decal_params={"capacity": 0}))
    with pytest.raises(TechniqueError, match="unknown parameter"):
        Renderer(ctx, scene, FrameConfig(lights="clustered", light_params={"tiles": 8}))
    with pytest.raises(TechniqueError, match="physical"):
        Renderer(ctx, scene, FrameConfig(lights="clustered", falloff="physical"))
