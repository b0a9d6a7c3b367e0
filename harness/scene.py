"""Scene description for decalbench: geometry, camera, decals, lights.

Everything here is host-side numpy (no Vulkan).  All per-element work is
vectorised; building a scene with 1e5 decals and 1e5 lights takes well under
a second.

Conventions
-----------
* World space is right-handed with +y up.
* View space: x right, y DOWN, z forward (right-handed).  ``Camera.view_rotation``
  returns the rows (right, down, forward); ``p_view = R @ (p - position)``.
* Clip space is Vulkan's: ``x_ndc = f/aspect * x/z``, ``y_ndc = f * y/z`` (y is
  already down, no flip), depth ``z_ndc = far*(z-near)/(z*(far-near))`` in
  [0, 1] (near -> 0, far -> 1, not reversed), ``w_clip = z``.
* Triangles are counter-clockwise around their normal: for a triangle (a, b, c),
  ``cross(b - a, c - a)`` points along the surface normal (front face).
* A decal is an oriented box.  ``rotation[n]`` has the decal's local x, y, z
  axes in world space as its COLUMNS; z is the projection axis and points out
  of the decorated surface.  ``p_local = R^T (p - center) / half_extents``;
  the point is inside when every ``|p_local| <= 1``.
* Decal textures: ``albedo[k, j, i]`` with i the column (u) and j the row (v);
  ``u = (x_local + 1)/2`` and ``v = (y_local + 1)/2``; texel centres at
  ``(i + 0.5)/S``.  Tangent-space normals have x along +u (local x), y along +v
  (local y) and z along the projection axis (z up = unperturbed).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = [
    "SceneError",
    "Camera",
    "Geometry",
    "Materials",
    "DecalMaterials",
    "Decals",
    "Lights",
    "Scene",
    "MAX_LAYERS",
    "MIN_HALF_EXTENT",
    "BUILTIN_SCENES",
    "builtin_scene",
    "sample_surface",
    "scatter_decals",
    "scatter_lights",
    "decal_frames",
    "with_decals",
    "with_lights",
    "load_scene",
    "load_mesh_scene",
    "load_toml_scene",
    "camera_for_bounds",
]

MAX_LAYERS = 4

# Smallest accepted decal half extent (world units) on every axis.  Degenerate
# (zero or near-zero thickness) boxes are REJECTED by Scene.validate, never
# clamped: a technique must not silently receive a different box than asked.
MIN_HALF_EXTENT = 1e-6

# Tolerances used by validation.
ORTHONORMAL_TOL = 1e-3
UNIT_TOL = 1e-3


class SceneError(ValueError):
    """Invalid scene data.  The message is one line naming the field and value."""


# ---------------------------------------------------------------------------
# message helpers


def _fmt(value: Any) -> str:
    """Short human form of a scalar / array for error messages."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value)).lower()
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        s = f"{x:.7g}"
        if "e" not in s and "." not in s:
            s += ".0"
        return s
    return repr(value)


def _first_bad(bad: np.ndarray) -> int | None:
    """Index along axis 0 of the first row holding a True, or None."""
    if bad.size == 0:
        return None
    rows = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
    if not rows.any():
        return None
    return int(np.argmax(rows))


def _raise_at(name: str, arr: np.ndarray, bad: np.ndarray, what: str) -> None:
    i = _first_bad(bad)
    if i is not None:
        raise SceneError(f"{name}[{i}] = {_fmt(arr[i])}: {what}")


def _check_array(name: str, arr: Any, shape: tuple, dtype) -> None:
    """shape entries: int (exact) or None (any)."""
    if not isinstance(arr, np.ndarray):
        raise SceneError(f"{name} = {type(arr).__name__}: must be a numpy array")
    if arr.dtype != np.dtype(dtype):
        raise SceneError(f"{name}.dtype = {arr.dtype}: must be {np.dtype(dtype)}")
    ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise SceneError(f"{name}.shape = {arr.shape}: must be {want}")


def _check_finite(name: str, arr: np.ndarray) -> None:
    if arr.dtype.kind == "f":
        _raise_at(name, arr, ~np.isfinite(arr), "must be finite")


def _coerce(name: str, x: Any, dtype) -> np.ndarray:
    """np.asarray with a clear error for values the dtype cannot hold."""
    dtype = np.dtype(dtype)
    if isinstance(x, np.ndarray) and x.dtype == dtype:
        return x
    try:
        a = np.asarray(x)
        if dtype.kind == "u" and a.dtype.kind in "iu" and a.size and a.min() < 0:
            flat = a.reshape(a.shape[0], -1) if a.ndim > 1 else a
            _raise_at(name, a, (flat < 0), "must be >= 0")
        return np.ascontiguousarray(a, dtype=dtype)
    except SceneError:
        raise
    except (TypeError, ValueError, OverflowError) as e:
        raise SceneError(f"{name} = {_fmt(x)}: cannot convert to {dtype} ({e})") from None


def _normalize(v: np.ndarray, axis: int = -1) -> np.ndarray:
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


# ---------------------------------------------------------------------------
# camera


def _vec3(x: Any) -> np.ndarray:
    return np.array(x, dtype=np.float64).reshape(3)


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
        return _normalize(self.target - self.position)

    def view_rotation(self) -> np.ndarray:
        """(3,3) float64, rows right, down, forward (view: x right, y down, z fwd)."""
        f = self.forward()
        r = np.cross(f, self.up)
        if np.linalg.norm(r) < 1e-9 * max(1.0, np.linalg.norm(self.up)):
            # looking along `up`: pick another reference so the frame stays defined
            alt = np.array([0.0, 0.0, -1.0]) if abs(f[1]) > 0.5 else np.array([0.0, 1.0, 0.0])
            r = np.cross(f, alt)
        r = _normalize(r)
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

    def view_projection(self) -> np.ndarray:
        return self.projection() @ self.view_matrix()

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

    def with_resolution(self, w: int, h: int) -> "Camera":
        return dataclasses.replace(self, width=int(w), height=int(h))

    def validate(self) -> None:
        for nm in ("position", "target", "up"):
            a = getattr(self, nm)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise SceneError(f"camera.{nm} = {_fmt(a)}: must be 3 finite numbers")
        fov = self.fov_y_deg
        if not (isinstance(fov, (int, float, np.number)) and math.isfinite(fov) and 0 < fov < 180):
            raise SceneError(f"camera.fov_y_deg = {_fmt(fov)}: must be in (0, 180)")
        n, f = self.near, self.far
        if not (math.isfinite(n) and n > 0):
            raise SceneError(f"camera.near = {_fmt(n)}: must be > 0")
        if not (math.isfinite(f) and f > n):
            raise SceneError(f"camera.far = {_fmt(f)}: must be > near ({_fmt(n)})")
        for nm in ("width", "height"):
            v = getattr(self, nm)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise SceneError(f"camera.{nm} = {_fmt(v)}: must be an integer >= 1")
        if np.linalg.norm(self.target - self.position) <= 0:
            raise SceneError(f"camera.target = {_fmt(self.target)}: must differ from camera.position")
        if np.linalg.norm(self.up) <= 0:
            raise SceneError(f"camera.up = {_fmt(self.up)}: must be non-zero")


# ---------------------------------------------------------------------------
# geometry and materials


@dataclass(eq=False)
class Geometry:
    positions: np.ndarray  # (V,3) float64
    normals: np.ndarray  # (V,3) float32 unit
    indices: np.ndarray  # (T,3) uint32, CCW around the normal
    material: np.ndarray  # (T,) uint32

    def __post_init__(self) -> None:
        self.positions = _coerce("geometry.positions", self.positions, np.float64)
        self.normals = _coerce("geometry.normals", self.normals, np.float32)
        self.indices = _coerce("geometry.indices", self.indices, np.uint32)
        self.material = _coerce("geometry.material", self.material, np.uint32)

    @property
    def num_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_triangles(self) -> int:
        return int(self.indices.shape[0])

    def triangle_vertices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = self.indices.astype(np.intp)
        p = self.positions
        return p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]

    def _cross(self) -> np.ndarray:
        a, b, c = self.triangle_vertices()
        return np.cross(b - a, c - a)

    def triangle_areas(self) -> np.ndarray:
        """(T,) float64."""
        return 0.5 * np.linalg.norm(self._cross(), axis=1)

    def face_normals(self) -> np.ndarray:
        """(T,3) float64 unit geometric normals (from the winding); zero for degenerate."""
        return _normalize(self._cross())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.num_vertices == 0:
            return np.zeros(3), np.zeros(3)
        return self.positions.min(axis=0), self.positions.max(axis=0)

    def total_area(self) -> float:
        return float(self.triangle_areas().sum())

    @staticmethod
    def concat(parts: Sequence["Geometry"]) -> "Geometry":
        parts = list(parts)
        if not parts:
            return Geometry(np.zeros((0, 3)), np.zeros((0, 3), np.float32),
                            np.zeros((0, 3), np.uint32), np.zeros(0, np.uint32))
        offs = np.cumsum([0] + [p.num_vertices for p in parts[:-1]])
        return Geometry(
            np.concatenate([p.positions for p in parts]),
            np.concatenate([p.normals for p in parts]),
            np.concatenate([p.indices.astype(np.int64) + o for p, o in zip(parts, offs)]).astype(np.uint32),
            np.concatenate([p.material for p in parts]),
        )

    def validate(self, num_materials: int) -> None:
        _check_array("geometry.positions", self.positions, (None, 3), np.float64)
        V = self.positions.shape[0]
        _check_array("geometry.normals", self.normals, (V, 3), np.float32)
        _check_array("geometry.indices", self.indices, (None, 3), np.uint32)
        T = self.indices.shape[0]
        _check_array("geometry.material", self.material, (T,), np.uint32)
        _check_finite("geometry.positions", self.positions)
        _check_finite("geometry.normals", self.normals)
        ln = np.linalg.norm(self.normals.astype(np.float64), axis=1)
        _raise_at("geometry.normals", self.normals, np.abs(ln - 1.0) > UNIT_TOL, "must be unit length")
        _raise_at("geometry.indices", self.indices, self.indices >= V, f"vertex index out of range (V = {V})")
        _raise_at("geometry.material", self.material, self.material >= num_materials,
                  f"surface material index out of range (M = {num_materials})")


@dataclass(eq=False)
class Materials:
    albedo: np.ndarray  # (M,3) float32 [0,1]
    roughness: np.ndarray  # (M,) float32 [0.02,1]
    metalness: np.ndarray  # (M,) float32 [0,1]
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.albedo = _coerce("materials.albedo", self.albedo, np.float32)
        self.roughness = _coerce("materials.roughness", self.roughness, np.float32)
        self.metalness = _coerce("materials.metalness", self.metalness, np.float32)
        self.names = tuple(self.names)

    def __len__(self) -> int:
        return int(self.albedo.shape[0])

    def validate(self) -> None:
        _check_array("materials.albedo", self.albedo, (None, 3), np.float32)
        M = self.albedo.shape[0]
        if M < 1:
            raise SceneError("materials: 0 materials: need at least 1")
        _check_array("materials.roughness", self.roughness, (M,), np.float32)
        _check_array("materials.metalness", self.metalness, (M,), np.float32)
        for nm in ("albedo", "roughness", "metalness"):
            _check_finite(f"materials.{nm}", getattr(self, nm))
        a = self.albedo
        _raise_at("materials.albedo", a, (a < 0) | (a > 1), "must be in [0, 1]")
        r = self.roughness
        _raise_at("materials.roughness", r, (r < 0.02) | (r > 1), "must be in [0.02, 1]")
        m = self.metalness
        _raise_at("materials.metalness", m, (m < 0) | (m > 1), "must be in [0, 1]")


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _value_noise(S: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """(S,S) smooth value noise in [0,1], bilinear-smoothstep interpolated lattice."""
    lat = rng.random((cells + 1, cells + 1))
    t = (np.arange(S) + 0.5) / S * cells
    i0 = np.minimum(t.astype(int), cells - 1)
    f = t - i0
    f = f * f * (3 - 2 * f)
    a = lat[i0][:, i0]
    b = lat[i0][:, i0 + 1]
    c = lat[i0 + 1][:, i0]
    d = lat[i0 + 1][:, i0 + 1]
    fy = f[:, None]
    fx = f[None, :]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def _height_to_normal(h: np.ndarray, strength: float) -> np.ndarray:
    """(S,S) height in texel units * strength -> (S,S,3) unit tangent-space normals."""
    S = h.shape[0]
    dv, du = np.gradient(h * S)  # axis 0 = v (rows), axis 1 = u (cols)
    n = np.stack([-strength * du, -strength * dv, np.ones_like(h)], axis=-1)
    return _normalize(n)


@dataclass(eq=False)
class DecalMaterials:
    albedo: np.ndarray  # (K,S,S,4) float32 rgba, alpha = coverage
    normal: np.ndarray  # (K,S,S,3) float32 tangent-space unit normals
    roughness: np.ndarray  # (K,) float32
    metalness: np.ndarray  # (K,) float32
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.albedo = _coerce("decal_materials.albedo", self.albedo, np.float32)
        self.normal = _coerce("decal_materials.normal", self.normal, np.float32)
        self.roughness = _coerce("decal_materials.roughness", self.roughness, np.float32)
        self.metalness = _coerce("decal_materials.metalness", self.metalness, np.float32)
        self.names = tuple(self.names)

    def __len__(self) -> int:
        return int(self.albedo.shape[0])

    @property
    def size(self) -> int:
        return int(self.albedo.shape[1])

    @staticmethod
    def default(size: int = 64) -> "DecalMaterials":
        """4 deterministic procedural materials: splat, ring, stripes, crack."""
        S = int(size)
        if S < 4:
            raise SceneError(f"decal_materials.size = {S}: must be >= 4")
        rng = np.random.default_rng(12345)
        c = (np.arange(S) + 0.5) / S * 2.0 - 1.0
        u = c[None, :]  # columns
        v = c[:, None]  # rows
        u, v = np.broadcast_arrays(u, v)
        r = np.hypot(u, v)
        th = np.arctan2(v, u)
        # border fade: outermost texel ring is exactly 0, ramps to 1 over ~12 % of the size
        edge = np.minimum(1.0 - np.abs(u), 1.0 - np.abs(v))
        fade = np.clip((edge - 1.5 / S) / 0.12, 0.0, 1.0)
        ones = np.ones_like(u)

        # 0: paint splat (soft disc with a wobbly rim)
        rim = 0.62 + 0.08 * np.sin(5 * th) + 0.04 * np.sin(11 * th + 1.3)
        a0 = 1.0 - _smoothstep(rim - 0.12, rim + 0.05, r)
        col0 = np.stack([0.75 * ones, 0.12 * ones, 0.10 * ones], -1)
        n0 = _height_to_normal(0.04 * a0, 1.0)

        # 1: ring
        a1 = np.exp(-(((r - 0.6) / 0.09) ** 2))
        col1 = np.stack([0.95 * ones, 0.80 * ones, 0.15 * ones], -1)
        n1 = _height_to_normal(0.03 * a1, 1.0)

        # 2: diagonal hazard stripes inside a square
        s = np.sin((u + v) * math.pi * 3.0)
        a2 = 0.5 + 0.5 * np.tanh(6.0 * s)
        col2 = np.stack([0.95 * ones, 0.95 * ones, 0.92 * ones], -1)
        n2 = _height_to_normal(0.01 * a2, 1.0)

        # 3: cracks + mottled grime, bumpy normals
        nz = 0.6 * _value_noise(S, 6, rng) + 0.4 * _value_noise(S, 13, rng)
        crack = np.exp(-((np.abs(nz - 0.5) / 0.035) ** 2))
        grime = 0.35 * _value_noise(S, 9, rng)
        a3 = np.clip(np.maximum(crack, grime) * (1.0 - _smoothstep(0.7, 1.0, r)), 0, 1)
        col3 = np.stack([0.10 * ones, 0.09 * ones, 0.08 * ones], -1)
        n3 = _height_to_normal(0.08 * (nz - crack * 0.5), 1.0)

        alphas = np.stack([a0, a1, a2, a3]) * fade[None]
        cols = np.stack([col0, col1, col2, col3])
        albedo = np.concatenate([cols, alphas[..., None]], axis=-1)
        normal = np.stack([n0, n1, n2, n3])
        return DecalMaterials(
            albedo=np.clip(albedo, 0.0, 1.0).astype(np.float32),
            normal=_normalize(normal).astype(np.float32),
            roughness=np.array([0.35, 0.5, 0.6, 0.9], np.float32),
            metalness=np.array([0.0, 0.8, 0.0, 0.0], np.float32),
            names=("splat", "ring", "stripes", "crack"),
        )

    def validate(self) -> None:
        _check_array("decal_materials.albedo", self.albedo, (None, None, None, 4), np.float32)
        K, S, S2 = self.albedo.shape[:3]
        if K < 1:
            raise SceneError("decal_materials: 0 materials: need at least 1")
        if S != S2 or S < 1:
            raise SceneError(f"decal_materials.albedo.shape = {self.albedo.shape}: textures must be square")
        _check_array("decal_materials.normal", self.normal, (K, S, S, 3), np.float32)
        _check_array("decal_materials.roughness", self.roughness, (K,), np.float32)
        _check_array("decal_materials.metalness", self.metalness, (K,), np.float32)
        for nm in ("albedo", "normal", "roughness", "metalness"):
            _check_finite(f"decal_materials.{nm}", getattr(self, nm))
        a = self.albedo
        _raise_at("decal_materials.albedo", a, (a < 0) | (a > 1), "must be in [0, 1]")
        ln = np.linalg.norm(self.normal.astype(np.float64), axis=-1)
        _raise_at("decal_materials.normal", ln, np.abs(ln - 1) > UNIT_TOL, "normals must be unit length")
        r = self.roughness
        _raise_at("decal_materials.roughness", r, (r < 0.02) | (r > 1), "must be in [0.02, 1]")
        m = self.metalness
        _raise_at("decal_materials.metalness", m, (m < 0) | (m > 1), "must be in [0, 1]")


# ---------------------------------------------------------------------------
# decals and lights


_DECAL_FIELDS = {
    "center": (np.float64, (3,)),
    "rotation": (np.float32, (3, 3)),
    "half_extents": (np.float32, (3,)),
    "layer": (np.uint32, ()),
    "weight": (np.float32, ()),
    "material": (np.uint32, ()),
    "opacity": (np.float32, ()),
}


@dataclass(eq=False)
class Decals:
    center: np.ndarray  # (N,3) float64
    rotation: np.ndarray  # (N,3,3) float32, COLUMNS = local x,y,z in world
    half_extents: np.ndarray  # (N,3) float32
    layer: np.ndarray  # (N,) uint32
    weight: np.ndarray  # (N,) float32
    material: np.ndarray  # (N,) uint32
    opacity: np.ndarray  # (N,) float32

    def __post_init__(self) -> None:
        for nm, (dt, _) in _DECAL_FIELDS.items():
            setattr(self, nm, _coerce(f"decals.{nm}", getattr(self, nm), dt))

    def __len__(self) -> int:
        return int(self.center.shape[0])

    @staticmethod
    def empty() -> "Decals":
        return Decals(**{nm: np.zeros((0,) + tail, dt) for nm, (dt, tail) in _DECAL_FIELDS.items()})

    @staticmethod
    def concat(*parts: "Decals | Iterable[Decals]") -> "Decals":
        """Decals.concat(a, b, c) or Decals.concat([a, b, c])."""
        if len(parts) == 1 and not isinstance(parts[0], Decals):
            parts = tuple(parts[0])
        if not parts:
            return Decals.empty()
        return Decals(**{nm: np.concatenate([getattr(p, nm) for p in parts]) for nm in _DECAL_FIELDS})

    def subset(self, idx: Any) -> "Decals":
        idx = np.asarray(idx)
        return Decals(**{nm: getattr(self, nm)[idx] for nm in _DECAL_FIELDS})

    def sort_order(self) -> np.ndarray:
        """Indices sorting by (layer, weight, index), all ascending."""
        n = len(self)
        return np.lexsort((np.arange(n), self.weight, self.layer))

    def axes(self) -> np.ndarray:
        return self.rotation.astype(np.float64)

    def aabbs(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact world AABB of each oriented box: center +- |R| @ half_extents."""
        ext = np.einsum("nij,nj->ni", np.abs(self.rotation.astype(np.float64)),
                        self.half_extents.astype(np.float64))
        return self.center - ext, self.center + ext

    def corners(self) -> np.ndarray:
        """(N,8,3) float64 world corners of each box."""
        s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
        loc = s[None, :, :] * self.half_extents.astype(np.float64)[:, None, :]  # (N,8,3)
        return self.center[:, None, :] + np.einsum("nij,nkj->nki", self.rotation.astype(np.float64), loc)

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """(P,3) world points -> (P,N,3) normalised local coords R^T (p - c) / h."""
        p = np.asarray(points, np.float64)
        d = p[:, None, :] - self.center[None, :, :]
        loc = np.einsum("pnj,nji->pni", d, self.rotation.astype(np.float64))
        return loc / self.half_extents.astype(np.float64)[None]

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(P,N) bool reference point-in-oriented-box test (float64, O(P*N))."""
        return np.all(np.abs(self.to_local(points)) <= 1.0, axis=-1)

    def validate(self, num_materials: int) -> None:
        _check_array("decals.center", self.center, (None, 3), np.float64)
        N = self.center.shape[0]
        for nm, (dt, tail) in _DECAL_FIELDS.items():
            _check_array(f"decals.{nm}", getattr(self, nm), (N,) + tail, dt)
        for nm in _DECAL_FIELDS:
            _check_finite(f"decals.{nm}", getattr(self, nm))
        h = self.half_extents
        _raise_at("decals.half_extents", h, h <= 0, "must be > 0")
        _raise_at("decals.half_extents", h, h < MIN_HALF_EXTENT,
                  f"must be >= {MIN_HALF_EXTENT:g} (degenerate boxes are rejected)")
        R = self.rotation.astype(np.float64)
        if N:
            gram = np.einsum("nki,nkj->nij", R, R)
            err = np.abs(gram - np.eye(3)).max(axis=(1, 2))
            det = np.linalg.det(R)
            bad = (err > ORTHONORMAL_TOL) | (np.abs(det - 1.0) > ORTHONORMAL_TOL)
            _raise_at("decals.rotation", self.rotation, bad,
                      f"must be orthonormal with det +1 (tolerance {ORTHONORMAL_TOL:g})")
        _raise_at("decals.layer", self.layer, self.layer >= MAX_LAYERS,
                  f"unknown layer (must be < MAX_LAYERS = {MAX_LAYERS})")
        w = self.weight
        _raise_at("decals.weight", w, ~(w > 0), "must be > 0")
        o = self.opacity
        _raise_at("decals.opacity", o, (o < 0) | (o > 1), "must be in [0, 1]")
        _raise_at("decals.material", self.material, self.material >= num_materials,
                  f"decal material index out of range (K = {num_materials})")


_LIGHT_FIELDS = {
    "position": (np.float64, (3,)),
    "color": (np.float32, (3,)),
    "intensity": (np.float32, ()),
}


@dataclass(eq=False)
class Lights:
    position: np.ndarray  # (M,3) float64
    color: np.ndarray  # (M,3) float32
    intensity: np.ndarray  # (M,) float32

    def __post_init__(self) -> None:
        for nm, (dt, _) in _LIGHT_FIELDS.items():
            setattr(self, nm, _coerce(f"lights.{nm}", getattr(self, nm), dt))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    @staticmethod
    def empty() -> "Lights":
        return Lights(**{nm: np.zeros((0,) + tail, dt) for nm, (dt, tail) in _LIGHT_FIELDS.items()})

    @staticmethod
    def concat(*parts: "Lights | Iterable[Lights]") -> "Lights":
        if len(parts) == 1 and not isinstance(parts[0], Lights):
            parts = tuple(parts[0])
        if not parts:
            return Lights.empty()
        return Lights(**{nm: np.concatenate([getattr(p, nm) for p in parts]) for nm in _LIGHT_FIELDS})

    def subset(self, idx: Any) -> "Lights":
        idx = np.asarray(idx)
        return Lights(**{nm: getattr(self, nm)[idx] for nm in _LIGHT_FIELDS})

    def radius(self, tau: float) -> np.ndarray:
        """(M,) float32 influence radius where I/d^2 falls to tau: sqrt(I/tau)."""
        try:
            t = float(tau)
        except (TypeError, ValueError):
            raise SceneError(f"lights.radius tau = {_fmt(tau)}: must be a number > 0") from None
        if not (math.isfinite(t) and t > 0):
            raise SceneError(f"lights.radius tau = {_fmt(tau)}: must be > 0")
        return np.sqrt(self.intensity.astype(np.float64) / t).astype(np.float32)

    def validate(self) -> None:
        _check_array("lights.position", self.position, (None, 3), np.float64)
        N = self.position.shape[0]
        for nm, (dt, tail) in _LIGHT_FIELDS.items():
            _check_array(f"lights.{nm}", getattr(self, nm), (N,) + tail, dt)
        for nm in _LIGHT_FIELDS:
            _check_finite(f"lights.{nm}", getattr(self, nm))
        c = self.color
        _raise_at("lights.color", c, c < 0, "must be >= 0")
        i = self.intensity
        _raise_at("lights.intensity", i, i < 0, "must be >= 0")


# ---------------------------------------------------------------------------
# scene


_LIMIT_KEYS = {"max_decals": "decals", "max_lights": "lights", "max_triangles": "triangles"}


@dataclass(eq=False)
class Scene:
    name: str
    geometry: Geometry
    materials: Materials
    camera: Camera
    decals: Decals
    lights: Lights
    decal_materials: DecalMaterials
    sun_direction: np.ndarray  # (3,) float64 unit, TOWARDS the sun
    sun_color: np.ndarray  # (3,) float32
    ambient: float
    angle_fade: bool = True

    def __post_init__(self) -> None:
        self.sun_direction = _coerce("sun_direction", self.sun_direction, np.float64)
        self.sun_color = _coerce("sun_color", self.sun_color, np.float32)

    def validate(self, limits: dict | None = None) -> None:
        """Raise SceneError on the first problem found."""
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"name = {_fmt(self.name)}: must be a non-empty string")
        self.camera.validate()
        self.materials.validate()
        self.geometry.validate(len(self.materials))
        self.decal_materials.validate()
        self.decals.validate(len(self.decal_materials))
        self.lights.validate()
        sd = self.sun_direction
        if sd.shape != (3,) or not np.all(np.isfinite(sd)):
            raise SceneError(f"sun_direction = {_fmt(sd)}: must be 3 finite numbers")
        if abs(np.linalg.norm(sd) - 1.0) > UNIT_TOL:
            raise SceneError(f"sun_direction = {_fmt(sd)}: must be unit length")
        sc = self.sun_color
        if sc.shape != (3,) or not np.all(np.isfinite(sc)) or np.any(sc < 0):
            raise SceneError(f"sun_color = {_fmt(sc)}: must be 3 finite numbers >= 0")
        amb = self.ambient
        if not isinstance(amb, (int, float, np.number)) or not math.isfinite(amb) or amb < 0:
            raise SceneError(f"ambient = {_fmt(amb)}: must be a finite number >= 0")
        if limits:
            counts = {"decals": len(self.decals), "lights": len(self.lights),
                      "triangles": self.geometry.num_triangles}
            for key, lim in limits.items():
                if key not in _LIMIT_KEYS:
                    raise SceneError(f"limits.{key} = {_fmt(lim)}: unknown limit "
                                     f"(known: {', '.join(sorted(_LIMIT_KEYS))})")
                if lim is None:
                    continue
                what = _LIMIT_KEYS[key]
                if counts[what] > int(lim):
                    raise SceneError(f"{what}: {counts[what]} > device limit {int(lim)}")

    def summary(self) -> str:
        return (f"{self.name}: {self.geometry.num_triangles} triangles, {len(self.materials)} materials, "
                f"{len(self.decals)} decals, {len(self.lights)} lights, "
                f"{self.camera.width}x{self.camera.height}")


def with_decals(scene: Scene, decals: Decals) -> Scene:
    return dataclasses.replace(scene, decals=decals)


def with_lights(scene: Scene, lights: Lights) -> Scene:
    return dataclasses.replace(scene, lights=lights)


# ---------------------------------------------------------------------------
# procedural geometry


def _quads(centers, us, vs, mats) -> Geometry:
    """Quads c +- u +- v, normal along cross(u, v); two CCW triangles each."""
    c = np.asarray(centers, np.float64).reshape(-1, 3)
    u = np.asarray(us, np.float64).reshape(-1, 3)
    v = np.asarray(vs, np.float64).reshape(-1, 3)
    Q = c.shape[0]
    pos = np.stack([c - u - v, c + u - v, c + u + v, c - u + v], axis=1).reshape(-1, 3)
    n = _normalize(np.cross(u, v))
    nrm = np.repeat(n, 4, axis=0).astype(np.float32)
    base = (np.arange(Q, dtype=np.int64) * 4)[:, None]
    idx = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    mat = np.repeat(np.broadcast_to(np.asarray(mats, np.uint32), (Q,)), 2)
    return Geometry(pos, nrm, idx.astype(np.uint32), mat)


_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def _box(lo, hi, mat: int, skip: str = "-y") -> Geometry:
    """Axis-aligned box [lo, hi] with outward normals; faces named in `skip`
    ("+x -x +y -y +z -z", default the bottom, which would lie on the floor) are left out."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    c = (lo + hi) / 2
    h = (hi - lo) / 2
    all_faces = {  # name: (normal, u, v) with cross(u, v) = normal
        "+x": (_X, _Y * h[1], _Z * h[2]),
        "-x": (-_X, _Z * h[2], _Y * h[1]),
        "+y": (_Y, _Z * h[2], _X * h[0]),
        "-y": (-_Y, _X * h[0], _Z * h[2]),
        "+z": (_Z, _X * h[0], _Y * h[1]),
        "-z": (-_Z, _Y * h[1], _X * h[0]),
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
    u = np.tile(_Z * step / 2, (Q, 1))
    v = np.tile(_X * step / 2, (Q, 1))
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


MAT_STONE, MAT_FLOOR, MAT_PILLAR, MAT_WALL, MAT_STEP, MAT_MIRROR = range(6)
BUILTIN_SCENES = ("floor", "arena", "mirror-floor")


def _scene_common(name, geom, cam) -> Scene:
    return Scene(
        name=name,
        geometry=geom,
        materials=_default_materials(),
        camera=cam,
        decals=Decals.empty(),
        lights=Lights.empty(),
        decal_materials=DecalMaterials.default(),
        sun_direction=_normalize(np.array([0.35, 0.85, 0.40])),
        sun_color=np.array([1.0, 0.95, 0.85], np.float32),
        ambient=0.15,
        angle_fade=True,
    )


def builtin_scene(name: str, seed: int = 0, width: int = 320, height: int = 180) -> Scene:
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


# ---------------------------------------------------------------------------
# generators


def sample_surface(scene: Scene, n: int, rng: np.random.Generator, visible_only: bool = True,
                   front_facing: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted random surface points and their (unit, float64) face normals.

    With visible_only, only points inside the camera frustum are kept (oversample
    and reject in batches; deterministic for a given rng state).  With
    front_facing (only used together with visible_only) points on surfaces facing
    away from the camera are rejected too.  No occlusion test.
    Face normals are oriented to agree with the interpolated vertex normals.
    """
    n = int(n)
    if n < 0:
        raise SceneError(f"count = {n}: must be >= 0")
    g = scene.geometry
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    a, b, c = g.triangle_vertices()
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    total = area.sum()
    if not (total > 0):
        raise SceneError(f"geometry: total surface area {_fmt(total)}: cannot sample surface points")
    fn = _normalize(cr)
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
    got_p, got_n, have = [], [], 0
    batch = max(4096, 2 * n)
    for _ in range(64):
        p, nr = draw(batch)
        keep = cam.in_frustum(p)
        if front_facing:
            keep &= np.einsum("ij,ij->i", cam.position - p, nr) > 0
        p, nr = p[keep], nr[keep]
        got_p.append(p)
        got_n.append(nr)
        have += len(p)
        if have >= n:
            break
        frac = max(have, 1) / (batch * len(got_p))
        batch = int(min(max(4096, 1.3 * (n - have) / frac), 8_000_000))
    if have < n:
        raise SceneError(f"{scene.name}: only {have} of {n} surface samples visible from the camera")
    return np.concatenate(got_p)[:n], np.concatenate(got_n)[:n]


def decal_frames(normals: np.ndarray, spin_rad: Any = 0.0, tilt_rad: Any = 0.0) -> np.ndarray:
    """(N,3,3) float64 rotations (columns x, y, z): z = normal, x spun by spin about z,
    then the box tilted about its local x axis by tilt."""
    z = _normalize(np.asarray(normals, np.float64).reshape(-1, 3))
    N = z.shape[0]
    ref = np.where((np.abs(z[:, 1]) < 0.9)[:, None], _Y, _X)
    t0 = _normalize(np.cross(ref, z))
    b0 = np.cross(z, t0)
    sp = np.broadcast_to(np.asarray(spin_rad, np.float64), (N,))[:, None]
    x = np.cos(sp) * t0 + np.sin(sp) * b0
    y = np.cross(z, x)
    tl = np.broadcast_to(np.asarray(tilt_rad, np.float64), (N,))[:, None]
    y2 = np.cos(tl) * y + np.sin(tl) * z
    z2 = -np.sin(tl) * y + np.cos(tl) * z
    return np.stack([x, y2, z2], axis=2)


def scatter_decals(scene: Scene, n: int, size: float = 0.5, size_jitter: float = 0.0,
                   rotation_deg: float | None = None, thickness: float = 0.25, layers: int = 1,
                   seed: int = 0, visible_only: bool = True) -> Decals:
    """n decals centred on surface points, projecting along the surface normal.

    half_extents = (size/2, size/2, thickness*size/2) * s with one scale factor
    s ~ U[1-jitter, 1+jitter] per decal.  rotation_deg tilts each box about its
    local x axis (z then no longer equals the normal).
    """
    if not (size > 0 and math.isfinite(size)):
        raise SceneError(f"decals.size = {_fmt(size)}: must be > 0")
    if not (0 <= size_jitter < 1):
        raise SceneError(f"decals.size_jitter = {_fmt(size_jitter)}: must be in [0, 1)")
    if not (thickness > 0 and math.isfinite(thickness)):
        raise SceneError(f"decals.thickness = {_fmt(thickness)}: must be > 0")
    if not (1 <= int(layers) <= MAX_LAYERS):
        raise SceneError(f"decals.layers = {_fmt(layers)}: must be in [1, {MAX_LAYERS}]")
    rng = np.random.default_rng(seed)
    p, nr = sample_surface(scene, n, rng, visible_only)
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
        opacity=np.ones(n, np.float32),
    )


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    k = (np.array([5.0, 3.0, 1.0])[None, :] + h[:, None] * 6.0) % 6.0
    return v[:, None] - v[:, None] * s[:, None] * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def scatter_lights(scene: Scene, n: int, height: float = 0.1, intensity: float = 0.05,
                   seed: int = 0, visible_only: bool = True, intensity_jitter: float = 0.0) -> Lights:
    """n point lights at surface point + height * normal, saturated random hues.

    Seeded with default_rng([seed, 1]) so lights and decals with the same seed
    do not sit on the same points.
    """
    if not (math.isfinite(height)):
        raise SceneError(f"lights.height = {_fmt(height)}: must be finite")
    if not (intensity >= 0 and math.isfinite(intensity)):
        raise SceneError(f"lights.intensity = {_fmt(intensity)}: must be >= 0")
    if not (0 <= intensity_jitter < 1):
        raise SceneError(f"lights.intensity_jitter = {_fmt(intensity_jitter)}: must be in [0, 1)")
    rng = np.random.default_rng([int(seed), 1])
    p, nr = sample_surface(scene, n, rng, visible_only)
    n = len(p)
    col = _hsv_to_rgb(rng.random(n), rng.uniform(0.6, 1.0, n), np.ones(n))
    inten = intensity * (1.0 + intensity_jitter * rng.uniform(-1.0, 1.0, n))
    return Lights(position=p + height * nr, color=col.astype(np.float32),
                  intensity=inten.astype(np.float32))


# ---------------------------------------------------------------------------
# loading


def camera_for_bounds(lo: np.ndarray, hi: np.ndarray, width: int = 320, height: int = 180) -> Camera:
    """Camera near an upper corner of the bounding box, INSIDE it, looking at the centre.

    (Inside rather than outside: maps such as zdm2 have an enclosing hull.)
    near/far scale with the bounding-box diagonal.
    """
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    ext = hi - lo
    diag = float(np.linalg.norm(ext)) or 1.0
    centre = (lo + hi) / 2
    pos = centre + ext * np.array([0.35, 0.3, 0.35])
    tgt = centre - ext * np.array([0.0, 0.2, 0.0])
    return Camera(pos, tgt, fov_y_deg=60.0, near=diag * 1e-3, far=diag * 2.0, width=width, height=height)


def _mesh_material(geom) -> tuple[str, np.ndarray, float, float]:
    """(key, albedo rgb, roughness, metalness) from a trimesh visual."""
    vis = getattr(geom, "visual", None)
    mat = getattr(vis, "material", None)
    grey = np.array([0.6, 0.6, 0.6])
    if mat is None:
        return "default", grey, 0.8, 0.0
    key = getattr(mat, "name", None) or f"material_{id(mat)}"
    col = None
    rough, metal = 0.8, 0.0
    bcf = getattr(mat, "baseColorFactor", None)
    if bcf is not None:
        col = np.asarray(bcf, np.float64)[:3]
        col = col / 255.0 if col.max() > 1.0 else col
        rf = getattr(mat, "roughnessFactor", None)
        mf = getattr(mat, "metallicFactor", None)
        rough = 1.0 if rf is None else float(rf)
        metal = 1.0 if mf is None else float(mf)
    else:
        d = getattr(mat, "diffuse", None)
        if d is not None:
            col = np.asarray(d, np.float64)[:3] / 255.0
    if col is None or col.shape != (3,) or not np.all(np.isfinite(col)):
        col = grey
    return key, np.clip(col, 0, 1), float(np.clip(rough, 0.02, 1)), float(np.clip(metal, 0, 1))


def _area_weighted_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(V,3) vertex normals = normalised sum of adjacent face cross products (vectorised)."""
    cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    out = np.zeros((len(V), 3))
    flat = F.ravel()
    for k in range(3):  # 3 components, not a loop over elements
        out[:, k] = np.bincount(flat, weights=np.repeat(cr[:, k], 3), minlength=len(V))
    return out


def _mesh_vertex_normals(geom) -> np.ndarray:
    """Normals stored in the file when trimesh has them, else computed here (trimesh's own
    fallback without scipy is very slow and noisy)."""
    cache = getattr(geom, "_cache", None)
    try:
        has = cache is not None and "vertex_normals" in cache
    except Exception:
        has = False
    V = np.asarray(geom.vertices, np.float64)
    if has:
        n = np.asarray(geom.vertex_normals, np.float64)
        if n.shape == V.shape:
            return n
    return _area_weighted_normals(V, np.asarray(geom.faces, np.int64))


def load_mesh_scene(path: str | Path, width: int = 320, height: int = 180) -> Scene:
    """.glb / .gltf / .obj through trimesh: all meshes with world transforms applied."""
    import trimesh  # local import: loading is optional for builtin scenes

    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: mesh file not found")
    try:
        ts = trimesh.load(str(path), force="scene")
    except Exception as e:  # trimesh raises many kinds
        raise SceneError(f"{path}: cannot load mesh: {type(e).__name__}: {e}") from None
    parts: list[Geometry] = []
    mat_keys: dict[str, int] = {}
    mat_rows: list[tuple[np.ndarray, float, float]] = []
    for node in ts.graph.nodes_geometry:  # loop over meshes (few), not triangles
        T, gname = ts.graph[node]
        geom = ts.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        T = np.asarray(T, np.float64)
        M3 = T[:3, :3]
        V = np.asarray(geom.vertices, np.float64) @ M3.T + T[:3, 3]
        nrm = _mesh_vertex_normals(geom)
        nrm = nrm @ np.linalg.inv(M3)  # inverse-transpose transform
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 1e-12, nrm / np.where(ln > 1e-12, ln, 1), _Y)
        F = np.asarray(geom.faces, np.int64)
        if np.linalg.det(M3) < 0:
            F = F[:, ::-1]
        key, col, rough, metal = _mesh_material(geom)
        if key not in mat_keys:
            mat_keys[key] = len(mat_rows)
            mat_rows.append((col, rough, metal))
        mid = mat_keys[key]
        parts.append(Geometry(V, nrm.astype(np.float32), F.astype(np.uint32),
                              np.full(len(F), mid, np.uint32)))
    if not parts:
        raise SceneError(f"{path}: no triangle meshes found")
    geom = Geometry.concat(parts)
    mats = Materials(
        albedo=np.array([r[0] for r in mat_rows], np.float32),
        roughness=np.array([r[1] for r in mat_rows], np.float32),
        metalness=np.array([r[2] for r in mat_rows], np.float32),
        names=tuple(mat_keys),
    )
    lo, hi = geom.bounds()
    sc = _scene_common(path.stem, geom, camera_for_bounds(lo, hi, width, height))
    return dataclasses.replace(sc, materials=mats)


_MESH_SUFFIXES = (".glb", ".gltf", ".obj")


def load_scene(spec: str, seed: int = 0, width: int = 320, height: int = 180) -> Scene:
    """A builtin name, a mesh file (.glb/.gltf/.obj) or a .toml scene file."""
    spec_s = str(spec)
    if spec_s in BUILTIN_SCENES:
        return builtin_scene(spec_s, seed=seed, width=width, height=height)
    p = Path(spec_s)
    suf = p.suffix.lower()
    if suf == ".toml":
        return load_toml_scene(p, seed=seed, width=width, height=height)
    if suf in _MESH_SUFFIXES:
        return load_mesh_scene(p, width=width, height=height)
    raise SceneError(f"scene = {spec_s!r}: not a builtin ({', '.join(BUILTIN_SCENES)}) "
                     f"nor a {'/'.join(_MESH_SUFFIXES)}/.toml file")


# --- TOML -------------------------------------------------------------------

_TOP_KEYS = {"base", "mesh", "seed", "name", "camera", "decals", "lights",
             "sun_direction", "sun_color", "ambient", "angle_fade"}
_CAMERA_KEYS = {"position", "target", "up", "fov_y_deg", "near", "far"}
_DECAL_GEN_KEYS = {"count", "size", "size_jitter", "rotation_deg", "thickness", "layers", "seed",
                   "visible_only"}
_DECAL_EXPLICIT_KEYS = {"center", "half_extents", "normal", "spin_deg", "rotation_deg", "rotation",
                        "layer", "weight", "material", "opacity"}
_LIGHT_GEN_KEYS = {"count", "height", "intensity", "intensity_jitter", "seed", "visible_only"}
_LIGHT_EXPLICIT_KEYS = {"position", "color", "intensity"}


class _Toml:
    def __init__(self, path: Path):
        self.path = path

    def err(self, key: str, value: Any, what: str) -> SceneError:
        return SceneError(f"{self.path}: {key} = {_fmt(value)}: {what}")

    def check_keys(self, tbl: dict, allowed: set, where: str) -> None:
        for k in tbl:
            if k not in allowed:
                full = f"{where}.{k}" if where else k
                raise self.err(full, tbl[k], f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def num(self, tbl: dict, key: str, where: str, default=None, integer=False):
        if key not in tbl:
            return default
        v = tbl[key]
        full = f"{where}.{key}" if where else key
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(full, v, "must be an integer" if integer else "must be a number")
        if integer and not isinstance(v, int):
            raise self.err(full, v, "must be an integer")
        return v

    def boolean(self, tbl: dict, key: str, where: str, default=None):
        if key not in tbl:
            return default
        v = tbl[key]
        if not isinstance(v, bool):
            raise self.err(f"{where}.{key}" if where else key, v, "must be true or false")
        return v

    def string(self, tbl: dict, key: str, default=None):
        if key not in tbl:
            return default
        v = tbl[key]
        if not isinstance(v, str):
            raise self.err(key, v, "must be a string")
        return v

    def array(self, tbl: dict, key: str, where: str, tails: Sequence[tuple], dtype=np.float64,
              default=None) -> np.ndarray | None:
        """Numeric array whose shape is one of `tails` (None = any length)."""
        if key not in tbl:
            return default
        v = tbl[key]
        full = f"{where}.{key}"
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.err(full, v, "must be a (nested) list of numbers") from None
        if a.dtype == object or _has_bool(v):
            raise self.err(full, v, "must be a (nested) list of numbers")
        for tail in tails:
            if a.ndim == len(tail) and all(t is None or t == s for t, s in zip(tail, a.shape)):
                break
        else:
            want = " or ".join("(" + ", ".join("N" if t is None else str(t) for t in tl) + ")"
                               for tl in tails)
            raise self.err(full, v, f"shape {a.shape} must be {want}")
        if np.dtype(dtype).kind in "iu":
            if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
                raise self.err(full, v, "must be integers")
            if np.any(a < 0):
                raise self.err(full, v, "must be >= 0")
        return a.astype(dtype)

    def table(self, doc: dict, key: str) -> dict:
        v = doc.get(key, {})
        if not isinstance(v, dict):
            raise self.err(key, v, "must be a table")
        return v


def _has_bool(v: Any) -> bool:
    if isinstance(v, bool):
        return True
    if isinstance(v, list):
        return any(_has_bool(x) for x in v)
    return False


def load_toml_scene(path: str | Path, seed: int = 0, width: int = 320, height: int = 180) -> Scene:
    path = Path(path)
    t = _Toml(path)
    if not path.is_file():
        raise SceneError(f"{path}: scene file not found")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{path}: invalid TOML: {e}") from None
    t.check_keys(doc, _TOP_KEYS, "")
    seed = t.num(doc, "seed", "", seed, integer=True)
    base = t.string(doc, "base")
    mesh = t.string(doc, "mesh")
    if (base is None) == (mesh is None):
        raise SceneError(f"{path}: base = {_fmt(base)}, mesh = {_fmt(mesh)}: "
                         f"exactly one of 'base' or 'mesh' is required")
    if base is not None:
        if base not in BUILTIN_SCENES:
            raise t.err("base", base, f"unknown builtin scene (known: {', '.join(BUILTIN_SCENES)})")
        scene = builtin_scene(base, seed=seed, width=width, height=height)
    else:
        mp = (path.parent / mesh) if not Path(mesh).is_absolute() else Path(mesh)
        if mp.suffix.lower() not in _MESH_SUFFIXES:
            raise t.err("mesh", mesh, f"must be a {'/'.join(_MESH_SUFFIXES)} file")
        if not mp.is_file():
            raise t.err("mesh", mesh, f"file not found ({mp})")
        try:
            scene = load_mesh_scene(mp, width=width, height=height)
        except SceneError as e:
            raise SceneError(f"{path}: mesh: {e}") from None
    name = t.string(doc, "name", path.stem)
    scene = dataclasses.replace(scene, name=name)

    # camera
    ct = t.table(doc, "camera")
    t.check_keys(ct, _CAMERA_KEYS, "camera")
    cam = scene.camera
    kw: dict[str, Any] = {}
    for k in ("position", "target", "up"):
        a = t.array(ct, k, "camera", [(3,)])
        if a is not None:
            kw[k] = a
    for k in ("fov_y_deg", "near", "far"):
        v = t.num(ct, k, "camera")
        if v is not None:
            kw[k] = float(v)
    if kw:
        cam = dataclasses.replace(cam, **kw)
        cam.__post_init__()

    # global lighting
    extra: dict[str, Any] = {}
    sd = t.array(doc, "sun_direction", "scene", [(3,)])
    if sd is not None:
        nrm = np.linalg.norm(sd)
        if not (nrm > 0):
            raise t.err("sun_direction", doc["sun_direction"], "must be non-zero")
        extra["sun_direction"] = sd / nrm
    sc = t.array(doc, "sun_color", "scene", [(3,)])
    if sc is not None:
        extra["sun_color"] = sc.astype(np.float32)
    amb = t.num(doc, "ambient", "")
    if amb is not None:
        extra["ambient"] = float(amb)
    af = t.boolean(doc, "angle_fade", "")
    if af is not None:
        extra["angle_fade"] = af
    scene = dataclasses.replace(scene, camera=cam, **extra)

    # decals
    dt = t.table(doc, "decals")
    if dt:
        if "center" in dt:
            t.check_keys(dt, _DECAL_EXPLICIT_KEYS, "decals")
            scene = with_decals(scene, _explicit_decals(t, dt))
        else:
            t.check_keys(dt, _DECAL_GEN_KEYS, "decals")
            count = t.num(dt, "count", "decals", None, integer=True)
            if count is None:
                raise SceneError(f"{path}: decals: needs 'count' (generated) or 'center' (explicit)")
            if count < 0:
                raise t.err("decals.count", count, "must be >= 0")
            try:
                d = scatter_decals(
                    scene, count,
                    size=float(t.num(dt, "size", "decals", 0.5)),
                    size_jitter=float(t.num(dt, "size_jitter", "decals", 0.0)),
                    rotation_deg=t.num(dt, "rotation_deg", "decals", None),
                    thickness=float(t.num(dt, "thickness", "decals", 0.25)),
                    layers=t.num(dt, "layers", "decals", 1, integer=True),
                    seed=t.num(dt, "seed", "decals", seed, integer=True),
                    visible_only=t.boolean(dt, "visible_only", "decals", True),
                )
            except SceneError as e:
                raise SceneError(f"{path}: {e}") from None
            scene = with_decals(scene, d)

    # lights
    lt = t.table(doc, "lights")
    if lt:
        if "position" in lt:
            t.check_keys(lt, _LIGHT_EXPLICIT_KEYS, "lights")
            pos = t.array(lt, "position", "lights", [(None, 3)])
            n = len(pos)
            col = t.array(lt, "color", "lights", [(n, 3), (3,)], default=np.ones(3))
            inten = t.array(lt, "intensity", "lights", [(n,), ()], default=np.array(0.05))
            lights = Lights(pos, np.broadcast_to(col, (n, 3)).astype(np.float32),
                            np.broadcast_to(inten, (n,)).astype(np.float32))
            scene = with_lights(scene, lights)
        else:
            t.check_keys(lt, _LIGHT_GEN_KEYS, "lights")
            count = t.num(lt, "count", "lights", None, integer=True)
            if count is None:
                raise SceneError(f"{path}: lights: needs 'count' (generated) or 'position' (explicit)")
            if count < 0:
                raise t.err("lights.count", count, "must be >= 0")
            try:
                lights = scatter_lights(
                    scene, count,
                    height=float(t.num(lt, "height", "lights", 0.1)),
                    intensity=float(t.num(lt, "intensity", "lights", 0.05)),
                    intensity_jitter=float(t.num(lt, "intensity_jitter", "lights", 0.0)),
                    seed=t.num(lt, "seed", "lights", seed, integer=True),
                    visible_only=t.boolean(lt, "visible_only", "lights", True),
                )
            except SceneError as e:
                raise SceneError(f"{path}: {e}") from None
            scene = with_lights(scene, lights)
    try:
        scene.validate()
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None
    return scene


def _explicit_decals(t: _Toml, dt: dict) -> Decals:
    c = t.array(dt, "center", "decals", [(None, 3)])
    n = len(c)
    he = t.array(dt, "half_extents", "decals", [(n, 3), (3,)], default=np.array([0.25, 0.25, 0.0625]))
    he = np.broadcast_to(he, (n, 3))
    if "rotation" in dt:
        for k in ("normal", "spin_deg", "rotation_deg"):
            if k in dt:
                raise t.err(f"decals.{k}", dt[k], "cannot be combined with decals.rotation")
        R = t.array(dt, "rotation", "decals", [(n, 3, 3), (3, 3)])
        R = np.broadcast_to(R, (n, 3, 3))
    else:
        nrm = t.array(dt, "normal", "decals", [(n, 3), (3,)], default=_Y)
        nrm = np.broadcast_to(nrm, (n, 3))
        ln = np.linalg.norm(nrm, axis=1)
        i = _first_bad(~(ln > 0))
        if i is not None:
            raise t.err(f"decals.normal[{i}]", nrm[i], "must be non-zero")
        spin = t.array(dt, "spin_deg", "decals", [(n,), ()], default=np.array(0.0))
        tilt = t.array(dt, "rotation_deg", "decals", [(n,), ()], default=np.array(0.0))
        R = decal_frames(nrm, np.radians(spin), np.radians(tilt))

    def col(key, default, dtype):
        a = t.array(dt, key, "decals", [(n,), ()], dtype=dtype, default=np.array(default, dtype))
        return np.broadcast_to(a, (n,)).astype(dtype)

    return Decals(
        center=c,
        rotation=R.astype(np.float32),
        half_extents=he.astype(np.float32),
        layer=col("layer", 0, np.uint32),
        weight=col("weight", 1.0, np.float32),
        material=col("material", 0, np.uint32),
        opacity=col("opacity", 1.0, np.float32),
    )
