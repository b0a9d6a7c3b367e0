"""Surface geometry and its materials: Geometry (an indexed triangle mesh with a material per
triangle) and Materials (albedo, roughness, metalness per surface material)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .validation import UNIT_TOL, SceneError, check_array, check_finite, check_magnitude, coerce, raise_at
from .vectors import normalize


@dataclass(eq=False)
class Geometry:
    positions: np.ndarray  # (V,3) float64
    normals: np.ndarray  # (V,3) float32 unit
    indices: np.ndarray  # (T,3) uint32, CCW around the normal
    material: np.ndarray  # (T,) uint32

    def __post_init__(self) -> None:
        self.positions = coerce("geometry.positions", self.positions, np.float64)
        self.normals = coerce("geometry.normals", self.normals, np.float32)
        self.indices = coerce("geometry.indices", self.indices, np.uint32)
        self.material = coerce("geometry.material", self.material, np.uint32)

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
        return normalize(self._cross())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if self.num_vertices == 0:
            return np.zeros(3), np.zeros(3)
        return self.positions.min(axis=0), self.positions.max(axis=0)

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
        check_array("geometry.positions", self.positions, (None, 3), np.float64)
        V = self.positions.shape[0]
        check_array("geometry.normals", self.normals, (V, 3), np.float32)
        check_array("geometry.indices", self.indices, (None, 3), np.uint32)
        T = self.indices.shape[0]
        check_array("geometry.material", self.material, (T,), np.uint32)
        check_magnitude("geometry.positions", self.positions)
        check_finite("geometry.normals", self.normals)
        ln = np.linalg.norm(self.normals.astype(np.float64), axis=1)
        raise_at("geometry.normals", self.normals, np.abs(ln - 1.0) > UNIT_TOL, "must be unit length")
        raise_at("geometry.indices", self.indices, self.indices >= V, f"vertex index out of range (V = {V})")
        raise_at("geometry.material", self.material, self.material >= num_materials,
                 f"surface material index out of range (M = {num_materials})")


@dataclass(eq=False)
class Materials:
    albedo: np.ndarray  # (M,3) float32 [0,1]
    roughness: np.ndarray  # (M,) float32 [0.02,1]
    metalness: np.ndarray  # (M,) float32 [0,1]
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.albedo = coerce("materials.albedo", self.albedo, np.float32)
        self.roughness = coerce("materials.roughness", self.roughness, np.float32)
        self.metalness = coerce("materials.metalness", self.metalness, np.float32)
        self.names = tuple(self.names)

    def __len__(self) -> int:
        return int(self.albedo.shape[0])

    def validate(self) -> None:
        check_array("materials.albedo", self.albedo, (None, 3), np.float32)
        M = self.albedo.shape[0]
        if M < 1:
            raise SceneError("materials: 0 materials: need at least 1")
        check_array("materials.roughness", self.roughness, (M,), np.float32)
        check_array("materials.metalness", self.metalness, (M,), np.float32)
        for nm in ("albedo", "roughness", "metalness"):
            check_finite(f"materials.{nm}", getattr(self, nm))
        a = self.albedo
        raise_at("materials.albedo", a, (a < 0) | (a > 1), "must be in [0, 1]")
        r = self.roughness
        raise_at("materials.roughness", r, (r < 0.02) | (r > 1), "must be in [0.02, 1]")
        m = self.metalness
        raise_at("materials.metalness", m, (m < 0) | (m > 1), "must be in [0, 1]")
