"""Camera: a pinhole camera looking from `position` at `target`, and its view and projection.

View space is x right, y down, z forward; the projection is Vulkan's (depth [0, 1], near -> 0,
far -> 1, not reversed); see the package docstring for the full conventions.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .validation import MAX_COORDINATE, SceneError, format_value
from .vectors import normalize


def _vec3(x: Any) -> np.ndarray:
    return np.array(x, dtype=np.float64).reshape(3)


# The field of view a camera may have (degrees). Placement draws surface points over the whole
# scene and keeps those the camera sees: below a degree, that is so small a part of any scene
# that the search finds none (a 1e-6 degree view would draw points for minutes); near 180
# degrees the projection degenerates.
MIN_FOV_DEG, MAX_FOV_DEG = 1.0, 170.0


@dataclass(eq=False)
class Camera:
    position: np.ndarray
    target: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_y_deg: float = 60.0
    near: float = 0.05
    far: float = 200.0
    width: int = 320
    height: int = 180

    def __post_init__(self) -> None:
        self.position = _vec3(self.position)
        self.target = _vec3(self.target)
        self.up = _vec3(self.up)

    @property
    def aspect(self) -> float:
        return float(self.width) / float(self.height)

    def forward(self) -> np.ndarray:
        return normalize(self.target - self.position)

    def view_rotation(self) -> np.ndarray:
        """(3,3) float64, rows right, down, forward (view: x right, y down, z fwd)."""
        f = self.forward()
        r = np.cross(f, self.up)
        if np.linalg.norm(r) < 1e-9 * max(1.0, np.linalg.norm(self.up)):
            # looking along `up`: pick another reference so the frame stays defined
            alt = np.array([0.0, 0.0, -1.0]) if abs(f[1]) > 0.5 else np.array([0.0, 1.0, 0.0])
            r = np.cross(f, alt)
        r = normalize(r)
        d = np.cross(f, r)
        return np.stack([r, d, f]).astype(np.float64)

    def view_matrix(self) -> np.ndarray:
        """(4,4) float64 world -> view."""
        R = self.view_rotation()
        m = np.eye(4)
        m[:3, :3] = R
        m[:3, 3] = -R @ self.position
        return m

    def projection(self) -> np.ndarray:
        """(4,4) float64 view -> Vulkan clip (depth [0,1], near->0, far->1)."""
        f = 1.0 / math.tan(math.radians(self.fov_y_deg) * 0.5)
        n, fa = float(self.near), float(self.far)
        p = np.zeros((4, 4))
        p[0, 0] = f / self.aspect
        p[1, 1] = f
        p[2, 2] = fa / (fa - n)
        p[2, 3] = -fa * n / (fa - n)
        p[3, 2] = 1.0
        return p

    def to_view(self, points: np.ndarray) -> np.ndarray:
        """(P,3) world -> (P,3) view space."""
        return (np.asarray(points, np.float64) - self.position) @ self.view_rotation().T

    def in_frustum(self, points: np.ndarray) -> np.ndarray:
        """(P,) bool: strictly inside the view frustum (near < z < far, |ndc| <= 1)."""
        v = self.to_view(points)
        z = v[:, 2]
        f = 1.0 / math.tan(math.radians(self.fov_y_deg) * 0.5)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = f / self.aspect * v[:, 0] / z
            y = f * v[:, 1] / z
        return (z > self.near) & (z < self.far) & (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0)

    def to_pixels(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, ok): the pixel column and row of each point at the camera's resolution, and
        whether it is in front of the camera and inside the image."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        clip = np.c_[p, np.ones(len(p))] @ (self.projection() @ self.view_matrix()).T
        w = clip[:, 3]
        ok = w > 0
        safe = np.where(ok, w, 1.0)
        x = np.floor((clip[:, 0] / safe * 0.5 + 0.5) * self.width).astype(np.int64)
        y = np.floor((clip[:, 1] / safe * 0.5 + 0.5) * self.height).astype(np.int64)
        ok &= (x >= 0) & (x < self.width) & (y >= 0) & (y < self.height)
        return x, y, ok

    def with_resolution(self, w: int, h: int) -> "Camera":
        return dataclasses.replace(self, width=int(w), height=int(h))

    def moved(self, where: str, **changes) -> "Camera":
        """This camera with `changes`, validated; an error is prefixed with `where` (the flag or
        the file and table that asked for it)."""
        cam = dataclasses.replace(self, **changes)
        try:
            cam.validate()
        except SceneError as exc:
            raise SceneError(f"{where}: {exc}") from None
        return cam

    def validate(self) -> None:
        for nm in ("position", "target", "up"):
            a = getattr(self, nm)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise SceneError(f"camera.{nm} = {format_value(a)}: must be 3 finite numbers")
            if np.abs(a).max() > MAX_COORDINATE:
                raise SceneError(f"camera.{nm} = {format_value(a)}: beyond +-{MAX_COORDINATE:g} (float32 on the "
                                 "GPU cannot hold its distances)")
        fov = self.fov_y_deg
        if not (isinstance(fov, (int, float, np.number)) and math.isfinite(fov) and MIN_FOV_DEG <= fov <= MAX_FOV_DEG):
            raise SceneError(f"camera.fov_y_deg = {format_value(fov)}: must be in [{MIN_FOV_DEG:g}, {MAX_FOV_DEG:g}] "
                             "degrees")
        n, f = self.near, self.far
        if not (math.isfinite(n) and n > 0):
            raise SceneError(f"camera.near = {format_value(n)}: must be > 0")
        if not (math.isfinite(f) and f > n):
            raise SceneError(f"camera.far = {format_value(f)}: must be > near ({format_value(n)})")
        if f > 4 * MAX_COORDINATE:  # a view across the largest scene, corner to corner, and then some
            raise SceneError(f"camera.far = {format_value(f)}: beyond {4 * MAX_COORDINATE:g}")
        for nm in ("width", "height"):
            v = getattr(self, nm)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise SceneError(f"camera.{nm} = {format_value(v)}: must be an integer >= 1")
        if np.linalg.norm(self.target - self.position) <= 0:
            raise SceneError(f"camera.target = {format_value(self.target)}: must differ from camera.position")
        if np.linalg.norm(self.up) <= 0:
            raise SceneError(f"camera.up = {format_value(self.up)}: must be non-zero")
