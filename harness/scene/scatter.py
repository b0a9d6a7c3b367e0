"""Random placement on a scene's surfaces: area-weighted surface sampling (optionally only what
the camera sees), decal frames from surface normals, and scatter_decals / scatter_lights.

Everything is seeded: the same scene, counts, parameters and seed give the same arrays."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from . import item_knobs as K
from .decals import MIN_HALF_EXTENT, Decals
from .lights import Lights
from .model import Scene
from .validation import MAX_COORDINATE, SceneError, format_value
from .vectors import X_AXIS, Y_AXIS, normalize

# The visible-surface search of sample_surface stops after this many drawn points or seconds: a
# view that sees so little of the scene that neither finds the points never will, and says so.
# (16M points: about 7 s on one core.) After ESTIMATE_DRAWS points the visible fraction so far
# decides: none visible (the camera sees less than a millionth of the surface), or a rate at which
# the rest would need more than the bound, stops it at once.
MAX_SURFACE_DRAWS = 16_000_000
MAX_SURFACE_SECONDS = 10.0
ESTIMATE_DRAWS = 1_000_000


def sample_surface(scene: Scene, n: int, rng: np.random.Generator,
                   visible_only: bool = K.VISIBLE_ONLY.default, front_facing: bool = True, visible=None,
                   sampler=None) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted random surface points and their (unit, float64) face normals.

    With visible_only, only points inside the camera frustum are kept (oversample
    and reject in batches; deterministic for a given rng state).  With
    front_facing (only used together with visible_only) points on surfaces facing
    away from the camera are rejected too.  `visible(points) -> bool mask` adds an
    occlusion test (harness.placement: against a G-buffer of the scene); without it
    there is none.  Face normals are oriented to agree with the interpolated vertex normals.
    """
    n = int(n)
    if n < 0:
        raise SceneError(f"count = {n}: must be >= 0")
    g = scene.geometry
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    if sampler is not None:  # another distribution (harness.placement: visible pixels)
        return sampler(n, rng)
    a, b, c = g.triangle_vertices()
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    total = area.sum()
    if not (total > 0):
        raise SceneError(f"geometry: total surface area {format_value(total)}: cannot sample surface points")
    fn = normalize(cr)
    # orient geometric normals like the shading normals (handles CW-wound imports)
    idx = g.indices.astype(np.intp)
    vn = g.normals[idx].astype(np.float64).sum(axis=1)
    fn = np.where((np.einsum("ij,ij->i", fn, vn) < 0)[:, None], -fn, fn)
    cdf = np.cumsum(area)
    cdf /= cdf[-1]

    def draw(m: int) -> tuple[np.ndarray, np.ndarray]:
        t = np.minimum(np.searchsorted(cdf, rng.random(m), side="right"), len(cdf) - 1)
        r1 = np.sqrt(rng.random(m))
        r2 = rng.random(m)
        w0 = (1 - r1)[:, None]
        w1 = (r1 * (1 - r2))[:, None]
        w2 = (r1 * r2)[:, None]
        p = w0 * a[t] + w1 * b[t] + w2 * c[t]
        return p, fn[t]

    if not visible_only:
        return draw(n)
    cam = scene.camera
    got_p, got_n, have, drawn = [], [], 0, 0
    batch = max(4096, 2 * n)
    t0 = time.perf_counter()
    while drawn < MAX_SURFACE_DRAWS and time.perf_counter() - t0 < MAX_SURFACE_SECONDS:
        batch = min(batch, MAX_SURFACE_DRAWS - drawn)
        p, nr = draw(batch)
        drawn += batch
        keep = cam.in_frustum(p)
        if front_facing:
            keep &= np.einsum("ij,ij->i", cam.position - p, nr) > 0
        if visible is not None and keep.any():
            keep[keep] = visible(p[keep])
        p, nr = p[keep], nr[keep]
        got_p.append(p)
        got_n.append(nr)
        have += len(p)
        if have >= n:
            break
        if drawn >= ESTIMATE_DRAWS and (not have or (n - have) * drawn / have > MAX_SURFACE_DRAWS):
            break  # at this rate the rest needs more draws than the bound allows: say so now
        frac = max(have, 1) / drawn
        # at most doubling what was drawn, so the estimate above comes before a large batch
        batch = int(min(max(4096, 1.3 * (n - have) / frac), 2 * drawn, 8_000_000))
    if have < n:
        raise SceneError(f"{scene.name}: only {have} of {n} surface samples visible from the camera (drew "
                         f"{drawn} area-weighted points in {time.perf_counter() - t0:.1f} s; the camera sees "
                         f"{f'{have / drawn:.2g}' if have else f'less than {1 / drawn:.2g}'} of the surface, "
                         f"fov_y_deg {format_value(cam.fov_y_deg)}): "
                         "widen the field of view, move the camera to see more of the scene, or place fewer items")
    return np.concatenate(got_p)[:n], np.concatenate(got_n)[:n]


def decal_frames(normals: np.ndarray, spin_rad: Any = 0.0, tilt_rad: Any = 0.0) -> np.ndarray:
    """(N,3,3) float64 rotations (columns x, y, z): z = normal, x spun by spin about z,
    then the box tilted about its local x axis by tilt."""
    z = normalize(np.asarray(normals, np.float64).reshape(-1, 3))
    N = z.shape[0]
    ref = np.where((np.abs(z[:, 1]) < 0.9)[:, None], Y_AXIS, X_AXIS)
    t0 = normalize(np.cross(ref, z))
    b0 = np.cross(z, t0)
    sp = np.broadcast_to(np.asarray(spin_rad, np.float64), (N,))[:, None]
    x = np.cos(sp) * t0 + np.sin(sp) * b0
    y = np.cross(z, x)
    tl = np.broadcast_to(np.asarray(tilt_rad, np.float64), (N,))[:, None]
    y2 = np.cos(tl) * y + np.sin(tl) * z
    z2 = -np.sin(tl) * y + np.cos(tl) * z
    return np.stack([x, y2, z2], axis=2)


def _check_options(kind: str, table: dict, **values) -> None:
    """Each option against its declaration (harness.scene.item_knobs), else a SceneError naming it
    as a scene file's key (`decals.size`)."""
    for key, v in values.items():
        problem = table[key].problem(v)
        if problem:
            raise SceneError(f"{kind}.{key} = {format_value(v)}: {problem}")


def check_decal_options(size: float, size_jitter: float = K.SIZE_JITTER.default,
                        thickness: float = K.THICKNESS.default, layers: int = K.LAYERS.default) -> None:
    """scatter_decals' options make boxes the scene model takes, else a SceneError naming the option
    (a TOML scene checks its [decals] with it when it loads, before anything is placed)."""
    _check_options("decals", K.GENERATED_DECALS, size=size, size_jitter=size_jitter, thickness=thickness,
                   layers=layers)
    # what no one option's bound says: the smallest and largest half extent of the boxes it makes
    smallest = size / 2 * min(1.0, thickness) * (1 - size_jitter)
    if smallest < MIN_HALF_EXTENT or size / 2 * max(1.0, thickness) * (1 + size_jitter) > MAX_COORDINATE:
        raise SceneError(f"decals.size = {format_value(size)}: with thickness {format_value(thickness)} and "
                         f"size_jitter {format_value(size_jitter)} a half extent reaches {format_value(smallest)}, "
                         f"outside [{MIN_HALF_EXTENT:g}, {MAX_COORDINATE:g}]")


def scatter_decals(scene: Scene, n: int, size: float = K.DECAL_SIZE.default,
                   size_jitter: float = K.SIZE_JITTER.default, rotation_deg: float | None = K.ROTATION.default,
                   thickness: float = K.THICKNESS.default, layers: int = K.LAYERS.default,
                   seed: int = K.SEED.default, visible_only: bool = K.VISIBLE_ONLY.default, visible=None,
                   sampler=None) -> Decals:
    """n decals centred on surface points, projecting along the surface normal.

    half_extents = (size/2, size/2, thickness*size/2) * s with one scale factor
    s ~ U[1-jitter, 1+jitter] per decal.  rotation_deg tilts each box about its
    local x axis (z then no longer equals the normal).
    """
    check_decal_options(size, size_jitter, thickness, layers)
    rng = np.random.default_rng(seed)
    p, nr = sample_surface(scene, n, rng, visible_only, visible=visible, sampler=sampler)
    n = len(p)
    spin = rng.uniform(0.0, 2 * math.pi, n)
    tilt = 0.0 if rotation_deg is None else np.radians(np.asarray(rotation_deg, np.float64))
    R = decal_frames(nr, spin, tilt)
    s = 1.0 + size_jitter * rng.uniform(-1.0, 1.0, n)
    he = np.array([size / 2, size / 2, thickness * size / 2])[None, :] * s[:, None]
    return Decals(
        center=p,
        rotation=R.astype(np.float32),
        half_extents=he.astype(np.float32),
        layer=rng.integers(0, int(layers), n).astype(np.uint32),
        weight=rng.uniform(0.5, 2.0, n).astype(np.float32),
        material=rng.integers(0, len(scene.decal_materials), n).astype(np.uint32),
        opacity=np.full(n, K.OPACITY.default, np.float32),
    )


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    k = (np.array([5.0, 3.0, 1.0])[None, :] + h[:, None] * 6.0) % 6.0
    return v[:, None] - v[:, None] * s[:, None] * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def check_light_options(height: float = K.LIGHT_HEIGHT.default, intensity: float = K.LIGHT_INTENSITY.default,
                        intensity_jitter: float = K.INTENSITY_JITTER.default) -> None:
    """scatter_lights' options are ones it takes, else a SceneError naming the option."""
    _check_options("lights", K.GENERATED_LIGHTS, height=height, intensity=intensity, intensity_jitter=intensity_jitter)


def scatter_lights(scene: Scene, n: int, height: float = K.LIGHT_HEIGHT.default,
                   intensity: float = K.LIGHT_INTENSITY.default, seed: int = K.SEED.default,
                   visible_only: bool = K.VISIBLE_ONLY.default, intensity_jitter: float = K.INTENSITY_JITTER.default,
                   visible=None, sampler=None) -> Lights:
    """n point lights at surface point + height * normal, saturated random hues.

    Seeded with default_rng([seed, 1]) so lights and decals with the same seed
    do not sit on the same points.
    """
    check_light_options(height, intensity, intensity_jitter)
    rng = np.random.default_rng([int(seed), 1])
    p, nr = sample_surface(scene, n, rng, visible_only, visible=visible, sampler=sampler)
    n = len(p)
    col = _hsv_to_rgb(rng.random(n), rng.uniform(0.6, 1.0, n), np.ones(n))
    inten = intensity * (1.0 + intensity_jitter * rng.uniform(-1.0, 1.0, n))
    return Lights(position=p + height * nr, color=col.astype(np.float32),
                  intensity=inten.astype(np.float32))


def box_lights(n: int, low, high, intensity: float = K.LIGHT_INTENSITY.default, seed: int = K.SEED.default) -> Lights:
    """n point lights uniformly at random in the axis-aligned box [low, high] (world units),
    saturated random hues, all of one intensity. Seeded like scatter_lights (default_rng([seed,
    1])): the same seed, box and count give the same lights; positions are drawn first, so the n
    positions of a smaller count are the first n of a larger one."""
    lo, hi = np.asarray(low, np.float64).reshape(3), np.asarray(high, np.float64).reshape(3)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise SceneError(f"lights.box = {format_value([lo, hi])}: needs [low, high] with high > low on every axis")
    _check_options("lights", K.GENERATED_LIGHTS, intensity=intensity)
    n = int(n)
    if n < 0:
        raise SceneError(f"count = {n}: must be >= 0")
    rng = np.random.default_rng([int(seed), 1])
    p = lo + rng.random((n, 3)) * (hi - lo)
    col = _hsv_to_rgb(rng.random(n), rng.uniform(0.6, 1.0, n), np.ones(n))
    return Lights(position=p, color=col.astype(np.float32), intensity=np.full(n, intensity, np.float32))
