"""Placement on what the camera sees, in the scene's own scale, from a viewpoint that sees the
level: the three things a loaded level needs before its decals and lights carry work.

The view (`View`) is one G-buffer render of the bare scene at the run's resolution: per pixel the
camera-relative position of the visible surface (occlusion included: it is the depth test).
  - visibility: a surface point is visible when it projects into the image and is not farther
    from the camera than the farthest visible surface around its pixel (3x3 pixels: the point
    and the pixel centre differ, by metres at grazing angles). Placement draws area-weighted surface points in
    the frustum (scene.scatter.sample_surface) and keeps the visible ones, so on an open scene
    (the built-in floor) it is exactly the frustum placement, and behind a wall nothing lands.
  - scale: the built-in scenes define the units (scale 1); a loaded mesh is scaled so that an
    item covers on average as many pixels as it would on the built-in floor (the mean of
    cos / distance^2 over where items land), and decal sizes, light heights and radii
    (intensity ~ scale^2) are multiplied by it.
  - distribution: `area` (area-weighted surface samples that are visible: far surfaces get many
    items, some smaller than a pixel; the built-in scenes' default) or `pixels` (uniform over the
    covered pixels, i.e. by solid angle: every item lands on a surface point it covers; the
    default for loaded meshes).
  - viewpoint (harness.viewpoint): for a mesh with no authored camera, a level (open space
    enclosed by surfaces facing it) is seen from inside its largest open space, an object (a
    closed solid, a quad, an open shell) from outside, framed whole.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from harness.scene.item_knobs import DECAL_SIZE

# footprint() of the built-in floor scene at its camera: the unit that loaded meshes are scaled to.
FLOOR_FOOTPRINT = 1.63e-3  # measured: 1.62e-3 at 320x180, 1.68e-3 at 1920x1017, 1.59e-3 at 160x90
SCALE_SAMPLES = 4096
# The visible work the scale aims at: true overlaps per decal of the default size on the built-in
# floor at 320x180 (measured: 14.7 with 2000 decals), scaled by resolution for other heights.
FLOOR_WORK_PER_DECAL = 14.7
FLOOR_WORK_HEIGHT = 180
CALIBRATION_WIDTH = 320
CALIBRATION_DECALS = 512
# A point is behind the visible surface when it is farther than the farthest surface around its
# pixel by more than this many pixel footprints.
PIXEL_TOLERANCE = 2.0


@dataclass
class View:
    """The scene's visible surface at the camera's resolution (camera-relative positions)."""
    position: np.ndarray   # (h, w, 3) float32, camera-relative
    normal: np.ndarray     # (h, w, 3) float32, facing the camera
    covered: np.ndarray    # (h, w) bool: a surface (not sky) at the pixel

    @classmethod
    def render(cls, ctx, scene) -> "View":
        from harness.measure import read_targets
        from harness.scene import Decals, Lights, with_decals, with_lights
        bare = with_lights(with_decals(scene, Decals.empty()), Lights.empty())
        t = read_targets(ctx, bare, ("position", "normal"), decals="none", lights="none", counters=False)
        pos, nrm = t["position"], t["normal"]
        return cls(np.ascontiguousarray(pos[..., :3]), np.ascontiguousarray(nrm[..., :3]), pos[..., 3] > 0.5)

    def pixel_sampler(self, camera):
        """sample(n, rng) -> (points, normals): the visible surface points of covered pixels,
        uniformly over the pixels (by solid angle: every item lands on a pixel it covers), without
        repeating a pixel while there are pixels left."""
        idx = np.flatnonzero(self.covered.reshape(-1))
        pos = self.position.reshape(-1, 3)[idx].astype(np.float64) + camera.position
        nrm = self.normal.reshape(-1, 3)[idx].astype(np.float64)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)

        def sample(n, rng):
            if not len(idx):
                from harness.scene import SceneError
                raise SceneError("the camera sees no surface: nothing to place items on")
            full, rest = divmod(int(n), len(idx))
            pick = np.concatenate([rng.permutation(len(idx)) for _ in range(full)] +
                                  [rng.choice(len(idx), rest, replace=False)]).astype(np.int64)
            return pos[pick], nrm[pick]
        return sample

    @property
    def distances(self) -> np.ndarray:
        return np.linalg.norm(self.position[self.covered].astype(np.float64), axis=-1)

    @property
    def median_distance(self) -> float:
        d = self.distances
        return float(np.median(d)) if d.size else 0.0

    @property
    def covered_fraction(self) -> float:
        return float(self.covered.mean())


def visibility_test(view: View, camera):
    """visible(points (N,3) world) -> (N,) bool, against the view's visible surface."""
    h, w = view.covered.shape
    dist = np.where(view.covered, np.linalg.norm(view.position, axis=-1), np.inf).astype(np.float64)
    # The farthest visible surface in each pixel's 3x3 neighbourhood bounds the distance of any
    # point inside the pixel, also at grazing angles (a floor near the horizon spans metres of
    # depth per pixel), while an occluder covers the neighbourhood of what it hides.
    pad = np.pad(dist, 1, mode="edge")
    vis_dist = np.max([pad[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)], axis=0)
    pixel_angle = 2.0 * math.tan(math.radians(camera.fov_y_deg) / 2) / h
    cam = camera.with_resolution(w, h)

    def visible(points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, np.float64)
        x, y, ok = cam.to_pixels(p)
        d = np.linalg.norm(p - camera.position, axis=1)
        surface = np.full(len(p), -np.inf)
        surface[ok] = vis_dist[y[ok], x[ok]]
        return ok & (d <= surface * (1.0 + PIXEL_TOLERANCE * pixel_angle) + 1e-6)

    return visible


def footprint(scene, visible) -> float:
    """Mean projected solid angle of a unit-size item where items land: visible, area-weighted
    surface samples, each contributing cos(angle to the view ray) / distance^2."""
    from harness.scene.scatter import sample_surface
    p, n = sample_surface(scene, SCALE_SAMPLES, np.random.default_rng(0), visible=visible)
    v = scene.camera.position - p
    d2 = np.einsum("ij,ij->i", v, v)
    cos = np.abs(np.einsum("ij,ij->i", v, n)) / np.sqrt(d2)
    return float(np.mean(cos / d2))


def scene_scale(scene, visible) -> float:
    """How much larger than the built-in scenes' units this scene's visible world is: the size
    at which an item covers on average as many pixels here as a unit item on the built-in floor
    (projected area ~ size^2 cos / distance^2, averaged where items land)."""
    f = footprint(scene, visible)
    return math.sqrt(FLOOR_FOOTPRINT / f) if f > 0 else 1.0


def calibrated_scale(ctx, scene, visible, scale: float, mode: str = "area") -> float:
    """The scale corrected by measurement: decals of the default size at `scale` are scattered
    (a few hundred, at a low resolution) and their true overlaps counted; the scale is then
    adjusted so that a decal covers as many pixels as on the built-in floor. The footprint
    estimate alone is off where surfaces are small (a decal then hangs over edges)."""
    from harness.measure import one_frame
    from harness.scene import Lights, scatter_decals, with_decals, with_lights
    cam = scene.camera
    w, h = CALIBRATION_WIDTH, max(1, round(CALIBRATION_WIDTH / cam.aspect))
    small = with_lights(replace(scene, camera=cam.with_resolution(w, h)), Lights.empty())
    view = View.render(ctx, small)
    vis = visibility_test(view, small.camera)
    sampler = view.pixel_sampler(small.camera) if mode == "pixels" else None
    target = FLOOR_WORK_PER_DECAL * (h / FLOOR_WORK_HEIGHT) ** 2
    for _ in range(2):
        d = scatter_decals(small, CALIBRATION_DECALS, size=DECAL_SIZE.default * scale, seed=0, visible=vis,
                           sampler=sampler)
        counted = one_frame(ctx, with_decals(small, d), decals="brute-force", lights="none", counters=True)
        work = counted.counters["decal_overlaps"] / CALIBRATION_DECALS
        if work <= 0:
            break
        step = math.sqrt(target / work)
        scale *= step
        if abs(step - 1) < 0.1:
            break
    return scale


