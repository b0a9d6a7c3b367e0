"""An independent check of where decals landed, for the placement tests: read on the CPU from a
G-buffer, not from the placement's own visibility test."""
import numpy as np

from harness.placement import View


def covering_fraction(ctx, scene) -> float:
    """Share of decals whose box holds the visible surface point of a pixel near its centre."""
    view = View.render(ctx, scene)
    cam, d = scene.camera, scene.decals
    h, w = view.covered.shape
    x, y, _ = cam.to_pixels(d.center)
    hit = np.zeros(len(d), bool)
    for dy in (-1, 0, 1):       # the 3x3 pixels around the centre, each for every decal at once
        for dx in (-1, 0, 1):
            xx, yy = np.clip(x + dx, 0, w - 1), np.clip(y + dy, 0, h - 1)
            p = view.position[yy, xx].astype(np.float64) + cam.position - d.center
            local = np.einsum("nij,ni->nj", d.rotation.astype(np.float64), p) / d.half_extents
            hit |= view.covered[yy, xx] & (np.abs(local).max(axis=1) <= 1.0)
    return float(hit.mean())
