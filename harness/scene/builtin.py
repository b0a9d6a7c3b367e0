"""The built-in procedural scenes (floor, arena, mirror-floor), the box / quad / floor-grid
builders they are made of, the default surface materials and the scene-wide defaults (decal
materials, sun, ambient light) that mesh scenes share."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from harness.constants import DEFAULT_SIZE

from .camera import Camera
from .decals import DecalMaterials, Decals
from .geometry import Geometry, Materials
from .lights import Lights
from .model import Scene
from .validation import SceneError
from .vectors import X_AXIS, Y_AXIS, Z_AXIS, normalize


def _quads(centers, us, vs, mats) -> Geometry:
    """Quads c +- u +- v, normal along cross(u, v); two CCW triangles each."""
    c = np.asarray(centers, np.float64).reshape(-1, 3)
    u = np.asarray(us, np.float64).reshape(-1, 3)
    v = np.asarray(vs, np.float64).reshape(-1, 3)
    Q = c.shape[0]
    pos = np.stack([c - u - v, c + u - v, c + u + v, c - u + v], axis=1).reshape(-1, 3)
    n = normalize(np.cross(u, v))
    nrm = np.repeat(n, 4, axis=0).astype(np.float32)
    base = (np.arange(Q, dtype=np.int64) * 4)[:, None]
    idx = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    mat = np.repeat(np.broadcast_to(np.asarray(mats, np.uint32), (Q,)), 2)
    return Geometry(pos, nrm, idx.astype(np.uint32), mat)


def _box(lo, hi, mat: int, skip: str = "-y") -> Geometry:
    """Axis-aligned box [lo, hi] with outward normals; faces named in `skip`
    ("+x -x +y -y +z -z", default the bottom, which would lie on the floor) are left out."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    c = (lo + hi) / 2
    h = (hi - lo) / 2
    all_faces = {  # name: (normal, u, v) with cross(u, v) = normal
        "+x": (X_AXIS, Y_AXIS * h[1], Z_AXIS * h[2]),
        "-x": (-X_AXIS, Z_AXIS * h[2], Y_AXIS * h[1]),
        "+y": (Y_AXIS, Z_AXIS * h[2], X_AXIS * h[0]),
        "-y": (-Y_AXIS, X_AXIS * h[0], Z_AXIS * h[2]),
        "+z": (Z_AXIS, X_AXIS * h[0], Y_AXIS * h[1]),
        "-z": (-Z_AXIS, Y_AXIS * h[1], X_AXIS * h[0]),
    }
    skipped = set(skip.split())
    faces = [f for k, f in all_faces.items() if k not in skipped]
    centers = [c + n * h for n, _, _ in faces]
    return _quads(centers, [f[1] for f in faces], [f[2] for f in faces], mat)


def _floor_grid(size: float, cells: int, mat: int, y: float = 0.0) -> Geometry:
    step = size / cells
    t = (np.arange(cells) + 0.5) * step - size / 2
    gx, gz = np.meshgrid(t, t, indexing="ij")
    c = np.stack([gx.ravel(), np.full(gx.size, y), gz.ravel()], axis=1)
    Q = c.shape[0]
    u = np.tile(Z_AXIS * step / 2, (Q, 1))
    v = np.tile(X_AXIS * step / 2, (Q, 1))
    return _quads(c, u, v, mat)


def _default_materials() -> Materials:
    names = ("stone_grey", "warm_floor", "dark_pillar", "wall_plaster", "step_stone", "polished_stone")
    return Materials(
        albedo=np.array([[0.50, 0.50, 0.50], [0.62, 0.47, 0.32], [0.16, 0.15, 0.17],
                         [0.72, 0.69, 0.62], [0.42, 0.42, 0.46], [0.10, 0.10, 0.11]], np.float32),
        roughness=np.array([0.8, 0.6, 0.4, 0.9, 0.7, 0.03], np.float32),
        metalness=np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.6], np.float32),
        names=names,
    )


# Rows of _default_materials(), in order.
MAT_STONE, MAT_FLOOR, MAT_PILLAR, MAT_WALL, MAT_STEP, MAT_MIRROR = range(6)
BUILTIN_SCENES = ("floor", "arena", "mirror-floor")


def _scene_common(name, geom, cam) -> Scene:
    """A scene of `geom` seen by `cam` with the default surface and decal materials, sun and
    ambient light, and no decals or lights."""
    return Scene(
        name=name,
        geometry=geom,
        materials=_default_materials(),
        camera=cam,
        decals=Decals.empty(),
        lights=Lights.empty(),
        decal_materials=DecalMaterials.default(),
        sun_direction=normalize(np.array([0.35, 0.85, 0.40])),
        sun_color=np.array([1.0, 0.95, 0.85], np.float32),
        ambient=0.15,
        angle_fade=True,
    )


def builtin_scene(name: str, seed: int = 0, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1]) -> Scene:
    """Procedural scenes; `seed` jitters pillar placement (same seed -> same arrays)."""
    rng = np.random.default_rng(seed)
    if name == "mirror-floor":
        # The floor scene with a polished (mirror-like, roughness 0.03) stretch of floor in front
        # of the camera: decals on the pillars and floor show up in it when reflections are on.
        s = builtin_scene("floor", seed, width, height)
        g = s.geometry
        centre = g.positions[g.indices].mean(axis=1)
        on_floor = np.abs(g.face_normals()[:, 1]) > 0.99
        patch = on_floor & (np.abs(centre[:, 1]) < 1e-6) & (np.abs(centre[:, 0]) < 7) & \
            (centre[:, 2] > -6) & (centre[:, 2] < 8)
        material = np.where(patch, MAT_MIRROR, g.material).astype(np.uint32)
        return dataclasses.replace(s, name="mirror-floor", geometry=dataclasses.replace(g, material=material))
    if name == "floor":
        parts = [_floor_grid(40.0, 20, MAT_FLOOR)]
        base = np.array([[-6, -8], [-3, -3], [3, -5], [6, -11], [-8, -14], [1, -15], [8, -2]], float)
        base += rng.uniform(-0.75, 0.75, base.shape)
        for x, z in base:  # a handful of pillars
            parts.append(_box([x - 0.4, 0.0, z - 0.4], [x + 0.4, 3.5, z + 0.4], MAT_PILLAR))
        # human eye height, pitched ~30 deg down: the top row is about at the horizon
        pos = np.array([0.0, 1.7, 12.0])
        pitch = math.radians(30.0)
        tgt = pos + np.array([0.0, -math.sin(pitch), -math.cos(pitch)]) * 5.0
        cam = Camera(pos, tgt, fov_y_deg=60.0, near=0.05, far=200.0, width=width, height=height)
        return _scene_common("floor", Geometry.concat(parts), cam)
    if name == "arena":
        S = 30.0
        hs = S / 2
        parts = [_floor_grid(S, 15, MAT_STONE)]
        t, H = 0.5, 6.0
        parts += [
            _box([-hs - t, 0, -hs - t], [hs + t, H, -hs], MAT_WALL),  # north
            _box([-hs - t, 0, hs], [hs + t, H, hs + t], MAT_WALL),  # south
            _box([-hs - t, 0, -hs], [-hs, H, hs], MAT_WALL),  # west
            _box([hs, 0, -hs], [hs + t, H, hs], MAT_WALL),  # east
        ]
        # staircase against the north wall, rising towards it (non-overlapping steps;
        # back faces would be coplanar with the next step / the wall, so they are left out)
        for k in range(6):
            z0 = -hs + (6 - k) * 0.6
            parts.append(_box([-4.0, 0.0, z0 - 0.6], [4.0, 0.3 * (k + 1), z0], MAT_STEP, skip="-y -z"))
        base = np.array([[-7, -6], [7, -6], [-7, 3], [7, 3], [0, 6], [-2, -1]], float)
        base += rng.uniform(-0.5, 0.5, base.shape)
        for x, z in base:
            parts.append(_box([x - 0.5, 0.0, z - 0.5], [x + 0.5, 5.0, z + 0.5], MAT_PILLAR))
        pos = np.array([-12.0, 2.2, 12.0])
        tgt = np.array([4.0, 0.8, -6.0])
        cam = Camera(pos, tgt, fov_y_deg=65.0, near=0.05, far=200.0, width=width, height=height)
        return _scene_common("arena", Geometry.concat(parts), cam)
    raise SceneError(f"builtin scene = {name!r}: unknown (known: {', '.join(BUILTIN_SCENES)})")
