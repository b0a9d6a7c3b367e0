"""Tests for harness.scene (host-side only, no GPU)."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from harness.workload import SceneSpec, build_scene
from harness.scene import (
    BUILTIN_SCENES,
    MAX_LAYERS,
    Camera,
    DecalMaterials,
    Decals,
    Lights,
    Scene,
    SceneError,
    builtin_scene,
    decal_frames,
    load_scene,
    sample_surface,
    scatter_decals,
    scatter_lights,
    with_decals,
    with_lights,
)

# Shared scene data is not in the repository: it lives in ../shared beside the repository root.
SHARED_SCENES = Path(__file__).resolve().parents[1].parent / "shared" / "scenes"
ZDM2 = SHARED_SCENES / "zdm2"


def _arrays(obj) -> dict[str, np.ndarray]:
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray):
            out[f.name] = v
        elif dataclasses.is_dataclass(v):
            out.update({f"{f.name}.{k}": a for k, a in _arrays(v).items()})
    return out


def _assert_same(a, b) -> None:
    aa, bb = _arrays(a), _arrays(b)
    assert aa.keys() == bb.keys()
    for k in aa:
        assert aa[k].dtype == bb[k].dtype, k
        np.testing.assert_array_equal(aa[k], bb[k], err_msg=k)


@pytest.fixture(scope="module")
def floor() -> Scene:
    return builtin_scene("floor")


@pytest.fixture(scope="module")
def arena() -> Scene:
    return builtin_scene("arena")


# --------------------------------------------------------------------------- builtin scenes


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_builtin_validates_and_is_deterministic(name):
    s1 = builtin_scene(name, seed=3)
    s2 = builtin_scene(name, seed=3)
    s1.validate()
    _assert_same(s1, s2)
    assert s1.geometry.num_triangles >= 300
    assert len(s1.decals) == 0 and len(s1.lights) == 0
    assert len(s1.materials) >= 3
    d1 = scatter_decals(s1, 500, layers=3, seed=9)
    d2 = scatter_decals(s2, 500, layers=3, seed=9)
    _assert_same(d1, d2)
    l1 = scatter_lights(s1, 500, seed=9)
    l2 = scatter_lights(s2, 500, seed=9)
    _assert_same(l1, l2)
    # different seeds give different placements
    d3 = scatter_decals(s1, 500, layers=3, seed=10)
    assert not np.array_equal(d1.center, d3.center)
    with_lights(with_decals(s1, d1), l1).validate()


def test_builtin_unknown_name():
    with pytest.raises(SceneError, match="nope"):
        builtin_scene("nope")


def test_floor_camera_sees_mostly_floor(floor):
    # most of the screen (ray directions through a pixel grid) hits the y=0 plane
    cam = floor.camera
    R = cam.view_rotation()
    f = 1 / math.tan(math.radians(cam.fov_y_deg) / 2)
    xs = np.linspace(-1, 1, 32)
    ys = np.linspace(-1, 1, 18)
    X, Y = np.meshgrid(xs, ys)
    d_view = np.stack([X.ravel() * cam.aspect / f, Y.ravel() / f, np.ones(X.size)], 1)
    d_world = d_view @ R  # R^T applied to rows
    t = -cam.position[1] / d_world[:, 1]
    hit = (t > 0) & (np.abs(cam.position[0] + t * d_world[:, 0]) < 20) & \
        (np.abs(cam.position[2] + t * d_world[:, 2]) < 20)
    assert hit.mean() > 0.6
    # pitched down about 30 degrees
    fwd = cam.forward()
    assert 25 < math.degrees(math.asin(-fwd[1])) < 35
    assert 1.2 < cam.position[1] < 2.2


def test_builtin_resolution_and_camera_conventions():
    s = builtin_scene("arena", width=640, height=360)
    assert (s.camera.width, s.camera.height) == (640, 360)
    c2 = s.camera.with_resolution(100, 50)
    assert (c2.width, c2.height) == (100, 50) and s.camera.width == 640
    cam = Camera(position=[0, 0, 0], target=[0, 0, -1], near=0.5, far=50.0, width=200, height=100)
    R = cam.view_rotation()
    np.testing.assert_allclose(R, [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    P = cam.projection()

    def ndc(pw):
        c = P @ np.append(cam.to_view(np.asarray([pw], float))[0], 1.0)
        return c[:3] / c[3], c[3]

    n, w = ndc([0, 0, -0.5])
    assert np.allclose(n, [0, 0, 0]) and np.isclose(w, 0.5)
    n, w = ndc([0, 0, -50])
    assert np.isclose(n[2], 1.0)
    f = 1 / math.tan(math.radians(60) / 2)
    n, _ = ndc([1.0, 1.0, -2.0])  # up-right in world -> +x, -y (y down) in NDC
    assert np.isclose(n[0], f / 2.0 * 0.5) and np.isclose(n[1], -f * 0.5)
    z = 7.0
    n, _ = ndc([0, 0, -z])
    assert np.isclose(n[2], 50 * (z - 0.5) / (z * 49.5))


# --------------------------------------------------------------------------- generators


def test_scatter_100k_decals_and_lights_fast(floor):
    t0 = time.perf_counter()
    d = scatter_decals(floor, 100_000, size=0.5, size_jitter=0.3, rotation_deg=30, layers=4, seed=1)
    lights = scatter_lights(floor, 100_000, seed=2)
    s = with_lights(with_decals(floor, d), lights)
    s.validate()
    dt = time.perf_counter() - t0
    assert len(d) == 100_000 and len(lights) == 100_000
    assert dt < 3.0, f"scatter + validate took {dt:.2f} s"


def test_visible_only_points_in_frustum(arena):
    rng = np.random.default_rng(0)
    p, n = sample_surface(arena, 5000, rng, visible_only=True)
    assert p.shape == (5000, 3) and n.shape == (5000, 3)
    assert arena.camera.in_frustum(p).all()
    assert np.all(np.einsum("ij,ij->i", arena.camera.position - p, n) > 0)  # front facing
    p2, _ = sample_surface(arena, 5000, np.random.default_rng(0), visible_only=False)
    assert not arena.camera.in_frustum(p2).all()


def _on_some_triangle(scene, pts, dirs, tol=1e-5):
    """(N,) bool: point lies inside some triangle whose normal equals dir."""
    a, b, c = scene.geometry.triangle_vertices()
    fn = scene.geometry.face_normals()
    d = pts[:, None, :] - a[None]  # (N,T,3)
    plane = np.abs(np.einsum("ntk,tk->nt", d, fn)) < tol
    same_n = np.einsum("nk,tk->nt", dirs, fn) > 1 - 1e-5
    e0, e1 = b - a, c - a
    d00 = np.einsum("tk,tk->t", e0, e0)
    d01 = np.einsum("tk,tk->t", e0, e1)
    d11 = np.einsum("tk,tk->t", e1, e1)
    d20 = np.einsum("ntk,tk->nt", d, e0)
    d21 = np.einsum("ntk,tk->nt", d, e1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= -tol) & (w >= -tol) & (v + w <= 1 + tol)
    return np.any(plane & same_n & inside, axis=1)


@pytest.mark.parametrize("name", BUILTIN_SCENES)
def test_decals_lie_on_surfaces(name):
    s = builtin_scene(name)
    d = scatter_decals(s, 300, seed=4, visible_only=False)
    z = d.rotation[:, :, 2].astype(np.float64)
    assert _on_some_triangle(s, d.center, z, tol=1e-4).all()
    # rotation orthonormal, right-handed; x and y in the surface plane
    R = d.rotation.astype(np.float64)
    np.testing.assert_allclose(np.einsum("nki,nkj->nij", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-5)
    np.testing.assert_allclose(d.half_extents, np.broadcast_to([0.25, 0.25, 0.0625], (300, 3)), rtol=1e-6)
    assert set(np.unique(d.layer)) == {0}
    assert np.all((d.weight >= 0.5) & (d.weight < 2.0))
    assert np.all(d.material < len(s.decal_materials))
    assert np.all(d.opacity == 1.0)
    # lights: surface point + height * normal
    lt = scatter_lights(s, 200, height=0.1, seed=4, visible_only=False)
    assert lt.position.shape == (200, 3)
    assert np.all(lt.color >= 0) and np.all(lt.color <= 1) and np.all(lt.color.max(1) > 0.99)
    assert np.all(lt.intensity == np.float32(0.05))


def test_tilted_decals(floor):
    d = scatter_decals(floor, 200, rotation_deg=60, seed=5, visible_only=False)
    on_floor = np.abs(d.center[:, 1]) < 1e-9
    z = d.rotation[on_floor, :, 2].astype(np.float64)
    # tilt about local x: angle between z and the (up) normal is 60 deg; x stays in plane
    np.testing.assert_allclose(z[:, 1], math.cos(math.radians(60)), atol=1e-5)
    np.testing.assert_allclose(d.rotation[on_floor, 1, 0], 0.0, atol=1e-5)
    flat = scatter_decals(floor, 200, seed=5, visible_only=False)
    lo_t, hi_t = d.aabbs()
    lo_f, hi_f = flat.aabbs()
    # tilting grows the box height (y extent) on floor decals
    assert np.all((hi_t - lo_t)[on_floor, 1] > (hi_f - lo_f)[on_floor, 1] + 1e-3)


def test_scatter_layers_and_jitter(floor):
    d = scatter_decals(floor, 4000, layers=MAX_LAYERS, size=1.0, size_jitter=0.5, seed=6)
    assert set(np.unique(d.layer).tolist()) == set(range(MAX_LAYERS))
    assert d.half_extents[:, 0].min() >= 0.25 - 1e-6 and d.half_extents[:, 0].max() <= 0.75 + 1e-6
    assert d.half_extents[:, 0].max() - d.half_extents[:, 0].min() > 0.4
    with pytest.raises(SceneError, match="layers"):
        scatter_decals(floor, 10, layers=MAX_LAYERS + 1)


# --------------------------------------------------------------------------- decal geometry


def _random_decals(n, seed=0) -> Decals:
    rng = np.random.default_rng(seed)
    R = decal_frames(rng.normal(size=(n, 3)), rng.uniform(0, 6.3, n), rng.uniform(-1.5, 1.5, n))
    return Decals(
        center=rng.uniform(-3, 3, (n, 3)),
        rotation=R.astype(np.float32),
        half_extents=rng.uniform(0.05, 1.0, (n, 3)).astype(np.float32),
        layer=rng.integers(0, MAX_LAYERS, n).astype(np.uint32),
        weight=rng.uniform(0.5, 2, n).astype(np.float32),
        material=rng.integers(0, 4, n).astype(np.uint32),
        opacity=np.ones(n, np.float32),
    )


def test_aabb_contains_corners_and_is_tight():
    d = _random_decals(500)
    lo, hi = d.aabbs()
    corners = d.corners()  # (N,8,3)
    assert np.all(corners >= lo[:, None, :] - 1e-9) and np.all(corners <= hi[:, None, :] + 1e-9)
    np.testing.assert_allclose(corners.min(axis=1), lo, atol=1e-9)
    np.testing.assert_allclose(corners.max(axis=1), hi, atol=1e-9)
    # an axis-aligned box: AABB equals centre +- half extents
    e = Decals.concat(d.subset([0]))
    e.rotation[:] = np.eye(3, dtype=np.float32)
    lo, hi = e.aabbs()
    np.testing.assert_allclose(hi - lo, 2 * e.half_extents.astype(np.float64))


def test_contains_matches_corner_and_midpoint_check():
    d = _random_decals(40, seed=1)
    R = d.rotation.astype(np.float64)
    h = d.half_extents.astype(np.float64)
    # points at local coords s*h for s in {-1,-0.5,0,0.5,1} (inside) and scaled by 1.01 / 0.99
    g = np.array([-1, -0.5, 0, 0.5, 1.0])
    S = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)  # (125,3)
    for scale, expect_inside in ((0.99, True), (1.02, False)):
        loc = S[None] * h[:, None, :] * scale  # (N,125,3)
        world = d.center[:, None, :] + np.einsum("nij,nkj->nki", R, loc)
        pts = world.reshape(-1, 3)
        inside = d.contains(pts)  # (P,N)
        own = inside.reshape(len(d), len(S), len(d))[np.arange(len(d)), :, np.arange(len(d))]  # (N,125)
        if expect_inside:
            assert own.all()
        else:
            on_boundary = np.abs(S).max(axis=1) == 1.0
            assert not own[:, on_boundary].any()
            assert own[:, ~on_boundary].all()
    assert d.contains(np.zeros((0, 3))).shape == (0, 40)
    assert Decals.empty().contains(np.zeros((5, 3))).shape == (5, 0)


def test_decals_soa_helpers():
    d = _random_decals(10)
    e = Decals.empty()
    assert len(e) == 0 and e.rotation.shape == (0, 3, 3) and e.layer.dtype == np.uint32
    c = Decals.concat(d, e, d.subset(np.arange(3)))
    assert len(c) == 13 and c.center.dtype == np.float64 and c.rotation.dtype == np.float32
    order = c.sort_order()
    key = list(zip(c.layer[order], c.weight[order], order))
    assert key == sorted(key)
    lt = Lights.empty()
    assert len(lt) == 0 and lt.position.shape == (0, 3)
    lt = Lights(position=np.zeros((2, 3)), color=np.ones((2, 3)), intensity=[4.0, 1.0])
    np.testing.assert_allclose(lt.radius(1.0), [2.0, 1.0])
    assert lt.radius(1.0).dtype == np.float32
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(SceneError, match="tau"):
            lt.radius(bad)


def test_decal_materials_default():
    m = DecalMaterials.default(32)
    m.validate()
    K = len(m)
    assert K >= 4 and m.albedo.shape == (K, 32, 32, 4) and m.normal.shape == (K, 32, 32, 3)
    a = m.albedo[..., 3]
    assert np.all(a[:, 0, :] == 0) and np.all(a[:, -1, :] == 0) and np.all(a[:, :, 0] == 0)
    assert np.all(a.max(axis=(1, 2)) > 0.5)
    np.testing.assert_allclose(np.linalg.norm(m.normal, axis=-1), 1.0, atol=1e-5)
    assert np.all(m.normal[..., 2] > 0)
    assert m.normal[3, ..., 2].min() < 0.999  # bumpy crack normals
    _assert_same(m, DecalMaterials.default(32))


# --------------------------------------------------------------------------- validation errors


def _break(scene: Scene, what: str) -> tuple[Scene, dict | None]:
    d = scene.decals
    lt = scene.lights
    limits = None

    def dec(**kw):
        return with_decals(scene, dataclasses.replace(d, **kw))

    if what == "nan_center":
        c = d.center.copy(); c[3, 1] = np.nan
        return dec(center=c), limits
    if what == "inf_light":
        p = lt.position.copy(); p[2, 0] = np.inf
        return with_lights(scene, dataclasses.replace(lt, position=p)), limits
    if what in ("zero_half", "neg_half", "tiny_half"):
        h = d.half_extents.copy(); h[3, 1] = {"zero_half": 0.0, "neg_half": -0.1, "tiny_half": 1e-8}[what]
        return dec(half_extents=h), limits
    one_bad_value = {"layer7": ("layer", 7), "weight0": ("weight", 0), "opacity2": ("opacity", 2),
                     "decal_material": ("material", 99)}
    if what in one_bad_value:
        field, value = one_bad_value[what]
        a = getattr(d, field).copy(); a[3] = value
        return dec(**{field: a}), limits
    if what == "surface_material":
        g = scene.geometry
        a = g.material.copy(); a[3] = 99
        return dataclasses.replace(scene, geometry=dataclasses.replace(g, material=a)), limits
    if what == "bad_index":
        g = scene.geometry
        a = g.indices.copy(); a[3, 2] = 10**6
        return dataclasses.replace(scene, geometry=dataclasses.replace(g, indices=a)), limits
    if what == "non_ortho":
        r = d.rotation.copy(); r[3] *= 1.1
        return dec(rotation=r), limits
    if what == "reflection":
        r = d.rotation.copy(); r[3, :, 0] *= -1
        return dec(rotation=r), limits
    if what == "neg_intensity":
        i = lt.intensity.copy(); i[2] = -1
        return with_lights(scene, dataclasses.replace(lt, intensity=i)), limits
    if what == "neg_color":
        c = lt.color.copy(); c[2, 1] = -0.5
        return with_lights(scene, dataclasses.replace(lt, color=c)), limits
    if what == "max_decals":
        return scene, {"max_decals": 10}
    if what == "max_lights":
        return scene, {"max_lights": 10}
    if what == "max_triangles":
        return scene, {"max_triangles": 10}
    cam = scene.camera
    if what == "fov":
        return dataclasses.replace(scene, camera=dataclasses.replace(cam, fov_y_deg=180.0)), limits
    if what == "near":
        return dataclasses.replace(scene, camera=dataclasses.replace(cam, near=0.0)), limits
    if what == "far":
        return dataclasses.replace(scene, camera=dataclasses.replace(cam, far=cam.near / 2)), limits
    if what == "width":
        return dataclasses.replace(scene, camera=dataclasses.replace(cam, width=0)), limits
    if what == "target":
        return dataclasses.replace(scene, camera=dataclasses.replace(cam, target=cam.position.copy())), limits
    raise AssertionError(what)


CASES = [
    ("nan_center", r"decals\.center\[3\].*nan.*finite"),
    ("inf_light", r"lights\.position\[2\].*inf.*finite"),
    ("zero_half", r"decals\.half_extents\[3\] = \[0\.25, 0\.0, 0\.0625\]: must be > 0"),
    ("neg_half", r"decals\.half_extents\[3\].*-0\.1.*must be > 0"),
    ("tiny_half", r"decals\.half_extents\[3\].*1e-08.*degenerate"),
    ("layer7", r"decals\.layer\[3\] = 7: unknown layer"),
    ("weight0", r"decals\.weight\[3\] = 0\.0: must be > 0"),
    ("opacity2", r"decals\.opacity\[3\] = 2\.0: must be in \[0, 1\]"),
    ("decal_material", r"decals\.material\[3\] = 99: .*out of range"),
    ("surface_material", r"geometry\.material\[3\] = 99: .*out of range"),
    ("bad_index", r"geometry\.indices\[3\] = \[.*1000000\]: .*out of range"),
    ("non_ortho", r"decals\.rotation\[3\] = .*orthonormal"),
    ("reflection", r"decals\.rotation\[3\] = .*det \+1"),
    ("neg_intensity", r"lights\.intensity\[2\] = -1\.0: must be >= 0"),
    ("neg_color", r"lights\.color\[2\] = \[.*-0\.5.*\]: must be >= 0"),
    ("max_decals", r"decals: 50 > device limit 10"),
    ("max_lights", r"lights: 20 > device limit 10"),
    ("max_triangles", r"triangles: \d+ > device limit 10"),
    ("fov", r"camera\.fov_y_deg = 180\.0"),
    ("near", r"camera\.near = 0\.0"),
    ("far", r"camera\.far = 0\.025"),
    ("width", r"camera\.width = 0"),
    ("target", r"camera\.target = \[.*\]: must differ"),
]


@pytest.fixture(scope="module")
def populated(floor) -> Scene:
    s = with_decals(floor, scatter_decals(floor, 50, seed=1))
    s = with_lights(s, scatter_lights(s, 20, seed=1))
    s.validate()
    s.validate({"max_decals": 50, "max_lights": 20, "max_triangles": 10**6})
    return s


@pytest.mark.parametrize("what,pattern", CASES, ids=[c[0] for c in CASES])
def test_validation_errors(populated, what, pattern):
    if what == "zero_half":
        # make the message value predictable
        h = populated.decals.half_extents.copy()
        h[3] = [0.25, 0.25, 0.0625]
        populated = with_decals(populated, dataclasses.replace(populated.decals, half_extents=h))
    bad, limits = _break(populated, what)
    with pytest.raises(SceneError, match=pattern) as ei:
        bad.validate(limits)
    msg = str(ei.value)
    assert "\n" not in msg
    assert isinstance(ei.value, ValueError)


def test_unknown_limit_key(populated):
    with pytest.raises(SceneError, match="max_bananas"):
        populated.validate({"max_bananas": 1})


def test_huge_limit_message(populated):
    # the count check uses the counts only, so fake a big scene cheaply
    with pytest.raises(SceneError, match=r"decals: 50 > device limit 16"):
        populated.validate({"max_decals": 16})


# --------------------------------------------------------------------------- loading


def _write(tmp_path: Path, text: str, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_builtin_by_name():
    s = load_scene("arena", seed=2, width=64, height=32)
    assert s.name == "arena" and s.camera.width == 64
    _assert_same(s, builtin_scene("arena", seed=2, width=64, height=32))
    with pytest.raises(SceneError, match="nope"):
        load_scene("nope")
    with pytest.raises(SceneError, match="missing.glb"):
        load_scene("/nonexistent/missing.glb")


def test_toml_generated(tmp_path):
    p = _write(tmp_path, """
base = "floor"
seed = 1
[camera]
position = [0.0, 2.0, 10.0]
target = [0, 0, 0]
fov_y_deg = 50
near = 0.1
far = 100.0
[decals]
count = 1000
size = 0.5
rotation_deg = 45
layers = 2
seed = 3
[lights]
count = 100
height = 0.1
intensity = 0.05
""")
    loaded = load_scene(str(p))  # the generated items are a recipe, placed when the scene is built
    assert len(loaded.decals) == 0 and loaded.placement["own"]["decals"]["count"] == 1000
    s = build_scene(SceneSpec(scene=str(p)))
    assert len(s.decals) == 1000 and len(s.lights) == 100
    assert set(np.unique(s.decals.layer).tolist()) <= {0, 1}
    np.testing.assert_allclose(s.camera.position, [0, 2, 10])
    assert s.camera.fov_y_deg == 50 and s.camera.near == 0.1
    s2 = build_scene(SceneSpec(scene=str(p)))
    _assert_same(s, s2)
    # the [decals] table matches scatter_decals with the same parameters
    base = dataclasses.replace(builtin_scene("floor", seed=1), camera=s.camera)
    ref = scatter_decals(base, 1000, size=0.5, rotation_deg=45, layers=2, seed=3)
    _assert_same(s.decals, ref)


def test_toml_explicit(tmp_path):
    p = _write(tmp_path, """
base = "arena"
[decals]
center = [[0, 0, 0], [1, 0, 1]]
half_extents = [[0.5, 0.5, 0.1], [0.2, 0.3, 0.1]]
normal = [0, 1, 0]
rotation_deg = [0, 30]
layer = [0, 1]
[lights]
position = [[0, 1, 0]]
color = [1, 0.5, 0.25]
intensity = 2.0
""")
    s = load_scene(str(p))
    assert len(s.decals) == 2 and len(s.lights) == 1
    np.testing.assert_allclose(s.decals.rotation[0, :, 2], [0, 1, 0], atol=1e-6)
    assert math.isclose(float(s.decals.rotation[1, 1, 2]), math.cos(math.radians(30)), abs_tol=1e-6)
    assert s.decals.layer.tolist() == [0, 1]
    np.testing.assert_allclose(s.lights.color[0], [1, 0.5, 0.25])


@pytest.mark.parametrize("text,pattern", [
    ('base = "floor"\nbogus = 3\n', r"bogus = 3: unknown key"),
    ('base = "floor"\n[camera]\nzoom = 2\n', r"camera\.zoom = 2: unknown key"),
    ('base = "floor"\n[decals]\ncount = 10\nsizee = 1.0\n', r"decals\.sizee = 1\.0: unknown key"),
    ('base = "floor"\n[camera]\nfov_y_deg = "wide"\n', r"camera\.fov_y_deg = 'wide': must be a number"),
    ('base = "floor"\n[camera]\nposition = [1, 2]\n', r"camera\.position = \[1, 2\]: shape"),
    ('base = "floor"\n[decals]\ncount = 1.5\n', r"decals\.count = 1\.5: must be an integer"),
    ('base = "floor"\n[decals]\ncenter = [[0,0,0]]\nlayer = [7]\n', r"decals\.layer\[0\] = 7: unknown layer"),
    ('base = "floor"\n[decals]\ncenter = [[0,0,0]]\nhalf_extents = [1, 0, 1]\n',
     r"decals\.half_extents\[0\] = \[1\.0, 0\.0, 1\.0\]: must be > 0"),
    ('base = "nowhere"\n', r"base = 'nowhere': unknown builtin"),
    ('mesh = "missing.glb"\n', r"mesh = 'missing.glb': file not found"),
    ('seed = 1\n', r"exactly one of 'base' or 'mesh'"),
    ('base = "floor"\n[camera]\nnear = 5\nfar = 1\n', r"camera\.far = 1\.0"),
    ('base = "floor\n', r"invalid TOML"),
])
def test_toml_errors(tmp_path, text, pattern):
    p = _write(tmp_path, text, "bad.toml")
    with pytest.raises(SceneError, match=pattern) as ei:
        load_scene(str(p))
    assert str(p) in str(ei.value)
    assert "\n" not in str(ei.value)


def test_toml_missing_file(tmp_path):
    p = tmp_path / "absent.toml"
    with pytest.raises(SceneError, match="absent.toml"):
        load_scene(str(p))


def test_obj_mesh_loading_small(tmp_path):
    # a unit quad without normals, plus a material colour; flat, so nothing tells whether it is
    # a floor or a wall, and it is kept as written (+y up)
    (tmp_path / "m.mtl").write_text("newmtl red\nKd 0.8 0.1 0.1\n")
    (tmp_path / "q.obj").write_text(
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl red\nf 1 2 3\nf 1 3 4\n")
    s = load_scene(str(tmp_path / "q.obj"))
    s.validate()
    assert s.notes[0].startswith("up: +y (not detected: the mesh is flat along z")
    assert s.geometry.num_triangles == 2
    np.testing.assert_allclose(np.abs(s.geometry.normals[:, 2]), 1.0, atol=1e-6)
    assert s.materials.albedo[0, 0] > 0.5 > s.materials.albedo[0, 1]
    lo, hi = s.geometry.bounds()
    assert np.all(s.camera.position >= lo - 1e-9) and np.all(s.camera.position <= hi + 1e-9)
    assert 0 < s.camera.near < s.camera.far
    # TOML with a mesh path relative to the file
    p = _write(tmp_path, 'mesh = "q.obj"\nscale = 1.0\n[decals]\ncount = 20\nvisible_only = false\n')
    s2 = build_scene(SceneSpec(scene=str(p)))
    assert len(s2.decals) == 20


@pytest.mark.parametrize("fname", ["zdm2.glb", "zdm2.obj"])
def test_zdm2_loads(fname):
    path = ZDM2 / fname
    if not path.is_file():
        pytest.skip(f"shared scene data missing: no {fname} in ../shared/scenes/zdm2 beside the repository")
    t0 = time.perf_counter()
    s = load_scene(str(path))
    s.validate()
    assert time.perf_counter() - t0 < 20
    assert s.geometry.num_triangles > 50_000
    lo, hi = s.geometry.bounds()
    ext = hi - lo
    if fname.endswith(".glb"):
        # Y-up after the node's +90 deg X rotation: about 77 x 36 x 60 m
        np.testing.assert_allclose(ext, [77.2, 36.0, 59.6], rtol=0.02)
    else:
        np.testing.assert_allclose(ext, [868, 324, 608], rtol=0.01)
        assert len(s.materials) == 84
    # the floor is a sizeable part of the area with upward normals
    fn = s.geometry.face_normals()
    area = s.geometry.triangle_areas()
    assert area[fn[:, 1] > 0.9].sum() / area.sum() > 0.1
    d = scatter_decals(s, 2000, seed=1)
    lt = scatter_lights(s, 2000, seed=1)
    with_lights(with_decals(s, d), lt).validate()
