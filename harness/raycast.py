"""Placement recipes a scene can declare (TOML `[decals] placement = "raycast"`, `[lights] box`),
as in Ikkala et al. 2024: decals placed by casting rays from the camera onto the surfaces it sees,
boxes of fixed extents oriented to the surface; lights uniformly at random in a fixed box.

Ray casting: the rasteriser resolves visibility (a visibility-buffer render of the bare scene
gives, per pixel, the id of the nearest triangle under the pixel centre: the triangle a primary
ray through that centre hits first), and the hit itself is computed on the host in float64, ray
against that triangle's plane. So a decal centre lies exactly on a triangle the camera sees, and
its projection axis is that triangle's geometric normal, turned towards the camera (meshes from
files are not reliably wound). The interpolated vertex normal is not used: on a crease it points
between two faces and the box would stand off both.

The rays go through the pixel centres of a fixed raster (RAY_RASTER_HEIGHT rows, the camera's
aspect), not the run's resolution: a sweep at 320x180 and one at 1920x1080 place the same decals.
Pixels are drawn without repetition while there are pixels left (seeded).
"""
from __future__ import annotations

import math

import numpy as np

# 540 rows: 518,400 distinct rays at 16:9, more than the largest count the experiment places.
RAY_RASTER_HEIGHT = 540
RAYCAST_DECAL_KEYS = ("extents",)


def pixel_rays(camera) -> tuple[np.ndarray, np.ndarray]:
    """(h*w, 3) unit world directions through the pixel centres (row-major, row 0 at the top of
    the image) and the origin; the inverse of Camera.to_pixels."""
    w, h = camera.width, camera.height
    t = math.tan(math.radians(camera.fov_y_deg) / 2)
    xs = ((np.arange(w) + 0.5) / w * 2 - 1) * t * camera.aspect
    ys = ((np.arange(h) + 0.5) / h * 2 - 1) * t
    R = camera.view_rotation()  # rows: right, down, forward
    d = R[2][None, None, :] + xs[None, :, None] * R[0][None, None, :] + ys[:, None, None] * R[1][None, None, :]
    d = d.reshape(-1, 3)
    return d / np.linalg.norm(d, axis=1, keepdims=True), camera.position.copy()


def render_triangle_ids(ctx, scene, width: int, height: int) -> np.ndarray:
    """(height, width) int64: the nearest triangle under each pixel centre, -1 where none."""
    import dataclasses

    from harness.measure import read_targets
    from harness.scene import Decals, Lights, with_decals, with_lights
    bare = with_lights(with_decals(scene, Decals.empty()), Lights.empty())
    bare = dataclasses.replace(bare, camera=scene.camera.with_resolution(width, height))
    ids = read_targets(ctx, bare, ("triangle_ids",), decals="none", lights="none", counters=False,
                       shading="visibility-buffer")["triangle_ids"].reshape(height, width)
    return ids.astype(np.int64) - 1  # the visibility buffer holds id + 1, 0 = nothing


def ray_hits(scene, camera, tri: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 hits of the rays through `pixels` (flat indices into camera's raster) with the
    triangles `tri` (one per pixel): (points, unit face normals facing the camera)."""
    dirs, origin = pixel_rays(camera)
    d = dirs[pixels]
    a, b, c = (v[tri] for v in scene.geometry.triangle_vertices())
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    denom = np.einsum("ij,ij->i", d, n)
    # A ray nearly in its triangle's plane (a wall seen edge-on) has no stable hit: the
    # rasteriser may still cover the pixel centre. Those fall back to the triangle's centroid.
    ok = np.abs(denom) > 1e-9
    s = np.einsum("ij,ij->i", a - origin, n) / np.where(ok, denom, 1.0)
    p = np.where(ok[:, None], origin + s[:, None] * d, (a + b + c) / 3)
    n = np.where((np.einsum("ij,ij->i", origin - p, n) < 0)[:, None], -n, n)
    return p, n


class RaycastSampler:
    """sample(n, rng) -> (points, normals) of rays cast from the camera onto the visible surface:
    the `sampler` of scene.scatter.sample_surface."""

    def __init__(self, ctx, scene, raster_height: int = RAY_RASTER_HEIGHT):
        cam = scene.camera
        h = int(raster_height)
        w = max(1, round(h * cam.aspect))
        self.camera = cam.with_resolution(w, h)
        ids = render_triangle_ids(ctx, scene, w, h).reshape(-1)
        self.pixels = np.flatnonzero(ids >= 0)
        self.tri = ids[self.pixels]
        self.scene = scene

    def __call__(self, n: int, rng: np.random.Generator):
        from harness.scene import SceneError
        m = len(self.pixels)
        if not m:
            raise SceneError(f"{self.scene.name}: the camera sees no surface: no ray hits anything to place on")
        full, rest = divmod(int(n), m)
        pick = np.concatenate([rng.permutation(m) for _ in range(full)] +
                              [rng.choice(m, rest, replace=False)]).astype(np.int64)
        return ray_hits(self.scene, self.camera, self.tri[pick], self.pixels[pick])


def raycast_decals(ctx, scene, n: int, extents, seed: int = 0, sampler: RaycastSampler | None = None):
    """n decals of full extents (x, y, z) centred on ray hits, local z along the face normal, spun
    at random about it; layer 0, weights and materials as scatter_decals draws them."""
    from harness.scene import Decals
    from harness.scene.scatter import decal_frames
    ext = np.asarray(extents, np.float64).reshape(3)
    rng = np.random.default_rng(seed)
    sampler = sampler or RaycastSampler(ctx, scene)
    p, nr = sampler(n, rng)
    n = len(p)
    R = decal_frames(nr, rng.uniform(0.0, 2 * math.pi, n))
    return Decals(center=p, rotation=R.astype(np.float32),
                  half_extents=np.broadcast_to(ext / 2, (n, 3)).astype(np.float32),
                  layer=np.zeros(n, np.uint32), weight=rng.uniform(0.5, 2.0, n).astype(np.float32),
                  material=rng.integers(0, len(scene.decal_materials), n).astype(np.uint32),
                  opacity=np.ones(n, np.float32))
