"""The hard cases as data: scenes where a technique is most likely to go wrong (far from the
origin, grazing angles, camera inside a decal or light volume, degenerate boxes, hundreds of
overlapping decals, extreme weights, opposite normals, lights at zero distance, NaN / inf input,
...), the scene helpers that build them, and the Variant / Case records the runner
(harness.hardcases.runner) consumes.

A case is a name, a description, an expectation (what must hold) and a builder returning
variants. A variant is one scene (or a scene that must be rejected) and what to vary: the decal
techniques (both blend modes) or the light techniques (the given falloffs), each with extra
parameter sets where the case needs them (clustered capacity, ray-query k / layout).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from harness.scene import (DecalMaterials, Decals, Geometry, Lights, Scene, SceneError, builtin_scene,
                           decal_frames, with_decals, with_lights)

W, H = 64, 48
CENTRE = np.array([0.0, 0.0, 12.0 - 1.7 / math.tan(math.radians(30)) * math.cos(math.radians(30))])
# Projection axis up (+y), local x = world x, local y = world -z (det +1).
UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float).T


# -- data ---------------------------------------------------------------------------------------------
@dataclass
class Variant:
    label: str
    scene: Scene
    kind: str = "decals"                      # which kind of technique is varied
    modes: tuple = ("ordered", "layered-wboit")   # blend modes (decals) or falloffs (lights)
    extra_params: dict = field(default_factory=dict)  # technique -> [params dict, ...] (besides defaults)
    reference_scene: Scene | None = None      # compare also against brute force of this scene
    expect_error: type | None = None          # the scene must be rejected with this error


@dataclass
class Case:
    key: str
    title: str
    expectation: str
    build: Callable[[], list[Variant]]


# -- scene helpers ------------------------------------------------------------------------------------
def floor(w=W, h=H, **kw) -> Scene:
    s = builtin_scene("floor", width=w, height=h)
    return dataclasses.replace(s, **kw) if kw else s


def make_decals(center, half_extents, rotation=None, layer=0, weight=1.0, material=0, opacity=1.0) -> Decals:
    c = np.atleast_2d(np.asarray(center, np.float64))
    n = len(c)
    R = UP if rotation is None else np.asarray(rotation, np.float64)
    return Decals(center=c, rotation=np.broadcast_to(R, (n, 3, 3)).astype(np.float32),
                  half_extents=np.broadcast_to(np.asarray(half_extents, np.float32), (n, 3)).copy(),
                  layer=np.broadcast_to(np.asarray(layer, np.uint32), (n,)).copy(),
                  weight=np.broadcast_to(np.asarray(weight, np.float32), (n,)).copy(),
                  material=np.broadcast_to(np.asarray(material, np.uint32), (n,)).copy(),
                  opacity=np.broadcast_to(np.asarray(opacity, np.float32), (n,)).copy())


def make_lights(position, intensity=0.3, color=(1.0, 0.9, 0.8)) -> Lights:
    p = np.atleast_2d(np.asarray(position, np.float64))
    n = len(p)
    return Lights(position=p, color=np.broadcast_to(np.asarray(color, np.float32), (n, 3)).copy(),
                  intensity=np.broadcast_to(np.asarray(intensity, np.float32), (n,)).copy())


def floor_points(n, seed, x=(-3.0, 3.0), z=(5.0, 10.5)) -> np.ndarray:
    """Points on the open floor in view (no pillar within 7 units)."""
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(*x, n), np.zeros(n), rng.uniform(*z, n)], 1)


def translate(scene: Scene, offset) -> Scene:
    o = np.asarray(offset, np.float64)
    g = scene.geometry
    cam = dataclasses.replace(scene.camera, position=scene.camera.position + o, target=scene.camera.target + o)
    d, li = scene.decals, scene.lights
    return dataclasses.replace(
        scene, camera=cam,
        geometry=Geometry(g.positions + o, g.normals, g.indices, g.material),
        decals=dataclasses.replace(d, center=d.center + o),
        lights=dataclasses.replace(li, position=li.position + o))


def flat_material(albedo=(0.8, 0.3, 0.2, 1.0), normal=(0.3, 0.3, 1.0), S=8, K=2) -> DecalMaterials:
    """K identical constant materials. K = 2 by default: with K = 1 the texture array has one
    layer and Context.image gives it a 2D view, which a sampler2DArray may not use (the
    'single decal material' variant of case 8 shows it)."""
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    return DecalMaterials(albedo=np.broadcast_to(np.asarray(albedo, np.float32), (K, S, S, 4)).copy(),
                          normal=np.broadcast_to(n.astype(np.float32), (K, S, S, 3)).copy(),
                          roughness=np.full(K, 0.5, np.float32), metalness=np.zeros(K, np.float32))


# -- the cases ------------------------------------------------------------------------------------------
def _far():
    base = floor()
    d = make_decals(floor_points(16, 1), (0.15, 0.15, 0.04), decal_frames(np.tile([0, 1, 0], (16, 1)),
                    np.linspace(0, 3, 16)), material=np.arange(16) % 4)
    li = make_lights(floor_points(4, 2) + [0, 0.3, 0], intensity=0.2)
    dec0, li0 = with_decals(base, d), with_lights(base, li)
    out = []
    for o in (1e3, 1e4, 1e5):
        off = np.array([1.0, 0.5, -1.0]) * o
        out.append(Variant(f"decals, offset {o:g}", translate(dec0, off), reference_scene=dec0))
        out.append(Variant(f"lights, offset {o:g}", translate(li0, off), kind="lights",
                           modes=("paper", "windowed", "physical"), reference_scene=li0))
    return out


def _grazing():
    out = []
    pts = floor_points(20, 3)
    for tilt in (80.0, 85.0, 89.9):
        R = decal_frames(np.tile([0, 1, 0], (20, 1)), np.linspace(0, 6, 20), math.radians(tilt))
        d = make_decals(pts, (0.6, 0.6, 0.3), R, material=np.arange(20) % 4)
        for fade in (True, False):
            out.append(Variant(f"tilt {tilt:g} deg, fade {'on' if fade else 'off'}",
                               with_decals(floor(angle_fade=fade), d)))
    # grazing view: camera 5 cm above the floor, looking along it
    s = floor()
    cam = dataclasses.replace(s.camera, position=np.array([0.0, 0.05, 12.0]), target=np.array([0.0, 0.0, 0.0]))
    gp = floor_points(20, 4, x=(-1.5, 1.5), z=(8.0, 11.8))  # the rows below the horizon that see them
    out.append(Variant("grazing view (camera 5 cm above the floor)",
                       with_decals(dataclasses.replace(s, camera=cam), make_decals(gp, (0.5, 0.5, 0.2)))))
    return out


def _inside():
    s = floor()
    cam = s.camera
    R = cam.view_rotation()                     # rows right, down, forward
    frame = np.stack([R[0], -R[1], -R[2]], 1)   # columns x = right, y = up, z = -forward; det +1
    inside = make_decals(cam.position, (3.0, 3.0, 3.0), material=2)
    near = make_decals(cam.position + R[2] * (0.01 + 2.5), (1.0, 0.6, 2.5), frame, material=0)
    side = make_decals(cam.position + R[2] * 0.03 + R[0] * 0.6, (0.8, 4.0, 4.0), material=1)
    li = make_lights(cam.position + [0, -0.5, 0], intensity=0.5)
    return [Variant("camera inside a decal box", with_decals(s, inside)),
            Variant("box crossing the near plane (front face 1 cm from the eye)", with_decals(s, near)),
            Variant("box cut by the near plane, camera beside it", with_decals(s, side)),
            Variant("camera inside a light's volume", with_lights(s, li), kind="lights",
                    modes=("paper", "windowed", "physical"))]


def _face_on_surface():
    pts = floor_points(12, 5)
    he = np.array([0.4, 0.4, 0.1])
    above = make_decals(pts + [0, he[2], 0], he, material=np.arange(12) % 4)       # bottom face on the floor
    below = make_decals(pts - [0, he[2], 0], he, material=np.arange(12) % 4)       # top face on the floor
    s = floor()
    return [Variant("bottom face on the floor", with_decals(s, above)),
            Variant("top face on the floor", with_decals(s, below))]


def degenerate_decals() -> list[tuple[str, Decals, int]]:
    """(label, decals, index of the bad decal)."""
    pts = floor_points(3, 6)
    out = []
    for label, he in (("zero thickness", (0.5, 0.5, 0.0)), ("1e-9 thick", (0.5, 0.5, 1e-9)),
                      ("zero width", (0.0, 0.5, 0.1)), ("negative", (0.5, -0.5, 0.1))):
        hes = np.array([[0.5, 0.5, 0.1], he, [0.5, 0.5, 0.1]], np.float32)
        out.append((label, make_decals(pts, hes), 1))
    return out


def _degenerate():
    return [Variant(f"{label} box (decal {i})", with_decals(floor(), d), expect_error=SceneError)
            for label, d, i in degenerate_decals()]


def _pile(n, layers, seed):
    rng = np.random.default_rng(seed)
    c = CENTRE + np.stack([rng.uniform(-0.1, 0.1, n), np.zeros(n), rng.uniform(-0.1, 0.1, n)], 1)
    R = decal_frames(np.tile([0, 1, 0], (n, 1)), rng.uniform(0, 2 * np.pi, n))
    he = np.stack([rng.uniform(0.3, 0.6, n)] * 2 + [np.full(n, 0.1)], 1)
    return make_decals(c, he, R, layer=rng.integers(0, layers, n), weight=rng.uniform(0.5, 2, n),
                       material=rng.integers(0, 4, n), opacity=rng.uniform(0.1, 0.6, n))


def _overlap256():
    extra = {"clustered": [{"capacity": 16}, {"capacity": 256}], "ray-query": [{"k": 32}, {"layout": "instances"}]}
    return [Variant("256 decals on one pixel, one layer", with_decals(floor(), _pile(256, 1, 7)), extra_params=extra),
            Variant("256 decals on one pixel, 4 layers", with_decals(floor(), _pile(256, 4, 8)), extra_params=extra)]


def _weights():
    pts = CENTRE + np.linspace(-0.3, 0.3, 13)[:, None] * [1, 0, 0.5]
    w = np.logspace(-6, 6, 13)
    mats = np.arange(13) % 4
    one = make_decals(pts, (0.5, 0.5, 0.1), weight=w, material=mats, opacity=0.7)
    layered = make_decals(pts, (0.5, 0.5, 0.1), weight=w, material=mats, layer=np.arange(13) % 4, opacity=0.7)
    zero = make_decals(floor_points(10, 9), (0.6, 0.6, 0.2), material=np.arange(10) % 4, opacity=0.0)
    return [Variant("weights 1e-6..1e6, one layer", with_decals(floor(), one)),
            Variant("weights 1e-6..1e6, 4 layers", with_decals(floor(), layered)),
            Variant("zero opacity", with_decals(floor(), zero))]


def opposite_pair(alpha=1.0, layers=(0, 0)) -> Decals:
    """Two coincident boxes whose decal normals are exact opposites: B = A turned 180 deg about
    (x - y)/sqrt(2), which maps x -> -y, y -> -x, z -> -z (a symmetry of a box with hx = hy)."""
    A = UP
    B = np.stack([-A[:, 1], -A[:, 0], -A[:, 2]], 1)
    return make_decals([CENTRE, CENTRE], (0.8, 0.8, 0.2), np.stack([A, B]), layer=layers, opacity=alpha)


def _opposite():
    s = floor(angle_fade=False)
    s = dataclasses.replace(s, decal_materials=flat_material())
    return [Variant("opposite normals, opaque, one layer", with_decals(s, opposite_pair(1.0))),
            Variant("opposite normals, alpha 0.5, one layer", with_decals(s, opposite_pair(0.5))),
            Variant("opposite normals, opaque, two layers", with_decals(s, opposite_pair(1.0, (0, 1)))),
            Variant(SINGLE_MATERIAL, with_decals(dataclasses.replace(s, decal_materials=flat_material(K=1)),
                                                 opposite_pair(0.5)), modes=("ordered",))]


SINGLE_MATERIAL = "single decal material (K = 1: a one-layer texture array)"


def _lights_extreme():
    s = floor()
    falloffs = ("paper", "windowed", "physical")
    on = make_lights([CENTRE, CENTRE + [1.0, 0, -1.0]], intensity=1.0)
    zero = make_lights([CENTRE + [0, 0.2, 0], CENTRE + [0.5, 0.1, 0]], intensity=[0.0, 0.3])
    hot = make_lights([CENTRE + [0, 0.5, 0]], intensity=1e6)
    hot_on = make_lights([CENTRE], intensity=1e6)
    return [Variant("light exactly on the floor", with_lights(s, on), kind="lights", modes=falloffs),
            Variant("intensity 0 (radius 0) beside a normal light", with_lights(s, zero), kind="lights", modes=falloffs),
            Variant("intensity 1e6", with_lights(s, hot), kind="lights", modes=falloffs),
            Variant("intensity 1e6 on the floor", with_lights(s, hot_on), kind="lights", modes=falloffs)]


def _empty_full_subpixel():
    s = floor()
    falloffs = ("paper", "windowed", "physical")
    full = make_decals([0, 0, 0], (60.0, 60.0, 8.0), material=3, opacity=0.8)
    sub = make_decals(floor_points(200, 10), (0.01, 0.01, 0.01), decal_frames(np.tile([0, 1, 0], (200, 1)),
                      np.linspace(0, 6, 200)), material=np.arange(200) % 4)
    full_light = make_lights([CENTRE + [0, 2, 0]], intensity=50.0)
    return [Variant("0 decals", s), Variant("0 lights", s, kind="lights", modes=falloffs),
            Variant("1 decal covering the screen (and the camera)", with_decals(s, full)),
            Variant("sub-pixel decals (0.02 wide, a pixel ~0.07)", with_decals(s, sub)),
            Variant("1 light covering the screen", with_lights(s, full_light), kind="lights", modes=falloffs)]


def _rotated():
    pts = floor_points(24, 11)
    out = []
    for deg in (0.0, 22.5, 45.0):
        R = decal_frames(np.tile([0, 1, 0], (24, 1)), math.radians(deg))
        out.append(Variant(f"spin {deg:g} deg", with_decals(floor(), make_decals(pts, (0.5, 0.5, 0.15), R,
                                                                                material=np.arange(24) % 4))))
    return out


def bad_inputs() -> list[tuple[str, Scene, str]]:
    """(label, scene with a NaN/inf somewhere, the field the SceneError must name)."""
    base = with_lights(with_decals(floor(), make_decals(floor_points(3, 12), (0.5, 0.5, 0.1))),
                       make_lights(floor_points(2, 13) + [0, 0.3, 0]))
    out = []
    for bad in (np.nan, np.inf, -np.inf):
        tag = {True: "nan"}.get(bool(np.isnan(bad)), "inf" if bad > 0 else "-inf")
        def dec(field_, fn):
            d = base.decals
            arr = getattr(d, field_).copy()
            fn(arr)
            return with_decals(base, dataclasses.replace(d, **{field_: arr}))

        def lit(field_, fn):
            li = base.lights
            arr = getattr(li, field_).copy()
            fn(arr)
            return with_lights(base, dataclasses.replace(li, **{field_: arr}))

        def put(a, idx=(1, 0)):
            a[idx] = bad
        g = base.geometry
        gp = g.positions.copy()
        gp[5, 1] = bad
        gn = g.normals.copy()
        gn[5, 1] = bad
        cam = dataclasses.replace(base.camera)
        cam.position = cam.position.copy()
        cam.position[0] = bad
        sd = base.sun_direction.copy()
        sd[0] = bad
        sc = base.sun_color.copy()
        sc[0] = bad
        out += [
            (f"decals.center {tag}", dec("center", put), "decals.center"),
            (f"decals.rotation {tag}", dec("rotation", lambda a: a.__setitem__((1, 0, 0), bad)), "decals.rotation"),
            (f"decals.half_extents {tag}", dec("half_extents", put), "decals.half_extents"),
            (f"decals.weight {tag}", dec("weight", lambda a: a.__setitem__(1, bad)), "decals.weight"),
            (f"decals.opacity {tag}", dec("opacity", lambda a: a.__setitem__(1, bad)), "decals.opacity"),
            (f"lights.position {tag}", lit("position", put), "lights.position"),
            (f"lights.color {tag}", lit("color", put), "lights.color"),
            (f"lights.intensity {tag}", lit("intensity", lambda a: a.__setitem__(1, bad)), "lights.intensity"),
            (f"geometry.positions {tag}", dataclasses.replace(base, geometry=Geometry(gp, g.normals, g.indices, g.material)),
             "geometry.positions"),
            (f"geometry.normals {tag}", dataclasses.replace(base, geometry=Geometry(g.positions, gn, g.indices, g.material)),
             "geometry.normals"),
            (f"camera.position {tag}", dataclasses.replace(base, camera=cam), "camera.position"),
            (f"sun_direction {tag}", dataclasses.replace(base, sun_direction=sd), "sun_direction"),
            (f"sun_color {tag}", dataclasses.replace(base, sun_color=sc), "sun_color"),
            (f"ambient {tag}", dataclasses.replace(base, ambient=float(bad)), "ambient"),
        ]
    return out


def _bad_inputs():
    return [Variant(label, scene, expect_error=SceneError) for label, scene, _ in bad_inputs()]


CASES = [
    Case("far-from-origin", "1. Scene far from the origin (offset 1e3, 1e4, 1e5), small decals",
         "image equals the same scene at the origin (max_abs <= 2/255): positions are camera-relative",
         _far),
    Case("grazing", "2. Steep decals (tilt 80..89.9 deg) with/without angle fade; grazing view",
         "every technique equals brute force; with fade on at >= 80 deg (cos < 0.2) decals vanish", _grazing),
    Case("inside", "3. Camera inside a decal box / a light volume; boxes crossing the near plane",
         "every technique equals brute force", _inside),
    Case("face-on-surface", "4. A box face exactly on the surface it decorates",
         "true-overlap counter images identical for every technique (and deterministic)", _face_on_surface),
    Case("degenerate", "5. Zero-thickness / degenerate boxes",
         "rejected at load with a SceneError naming decals.half_extents[i]; nothing rendered", _degenerate),
    Case("overlap-256", "6. 256 decals overlapping one pixel, one layer and four layers",
         "brute force equals float64; list techniques equal brute force or report their overflow in stats",
         _overlap256),
    Case("weights", "7. Extreme weights 1e-6..1e6; zero opacity",
         "every technique equals brute force; zero opacity leaves the image unchanged", _weights),
    Case("opposite-normals", "8. Two opposite decal normals blended",
         "no NaN (safe normal falls back to the geometric normal); equals brute force and float64", _opposite),
    Case("lights-extreme", "9. Light on a surface; intensity 0 (radius 0); intensity 1e6",
         "finite output; every technique equals brute force", _lights_extreme),
    Case("empty-full-subpixel", "10. 0 decals / 0 lights; one decal or light covering the screen; sub-pixel decals",
         "every technique equals brute force, true overlaps identical", _empty_full_subpixel),
    Case("rotated", "11. Decals rotated 0, 22.5, 45 deg about their normal",
         "images equal brute force; AABB techniques test more candidates as the AABBs grow", _rotated),
    Case("bad-input", "12. NaN / inf in scene input",
         "SceneError naming the field; nothing rendered", _bad_inputs),
]
CASE_BY_KEY = {c.key: c for c in CASES}
