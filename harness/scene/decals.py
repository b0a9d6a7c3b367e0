"""Decals and their materials: Decals (oriented boxes projecting a material onto the surfaces
inside them, ordered by layer and weight) and DecalMaterials (square texture sets)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .textures import default_decal_textures
from .validation import (ItemArrays, ORTHONORMAL_TOL, UNIT_TOL, SceneError, check_array, check_finite, check_magnitude, coerce,
                         raise_at)

# Number of decal blend layers: Decals.layer must be below it.
MAX_LAYERS = 4

# Smallest accepted decal half extent (world units) on every axis.  Degenerate
# (zero or near-zero thickness) boxes are REJECTED by Scene.validate, never
# clamped: a technique must not silently receive a different box than asked.
MIN_HALF_EXTENT = 1e-6

# The names of DecalMaterials.default(), in order.
DEFAULT_DECAL_MATERIALS = ("splat", "ring", "stripes", "crack")


@dataclass(eq=False)
class DecalMaterials:
    albedo: np.ndarray  # (K,S,S,4) float32 rgba, alpha = coverage
    normal: np.ndarray  # (K,S,S,3) float32 tangent-space unit normals
    roughness: np.ndarray  # (K,) float32
    metalness: np.ndarray  # (K,) float32
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.albedo = coerce("decal_materials.albedo", self.albedo, np.float32)
        self.normal = coerce("decal_materials.normal", self.normal, np.float32)
        self.roughness = coerce("decal_materials.roughness", self.roughness, np.float32)
        self.metalness = coerce("decal_materials.metalness", self.metalness, np.float32)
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
        albedo, normal = default_decal_textures(S)
        return DecalMaterials(
            albedo=albedo,
            normal=normal,
            roughness=np.array([0.35, 0.5, 0.6, 0.9], np.float32),
            metalness=np.array([0.0, 0.8, 0.0, 0.0], np.float32),
            names=DEFAULT_DECAL_MATERIALS,
        )

    def validate(self) -> None:
        check_array("decal_materials.albedo", self.albedo, (None, None, None, 4), np.float32)
        K, S, S2 = self.albedo.shape[:3]
        if K < 1:
            raise SceneError("decal_materials: 0 materials: need at least 1")
        if S != S2 or S < 1:
            raise SceneError(f"decal_materials.albedo.shape = {self.albedo.shape}: textures must be square")
        check_array("decal_materials.normal", self.normal, (K, S, S, 3), np.float32)
        check_array("decal_materials.roughness", self.roughness, (K,), np.float32)
        check_array("decal_materials.metalness", self.metalness, (K,), np.float32)
        for nm in ("albedo", "normal", "roughness", "metalness"):
            check_finite(f"decal_materials.{nm}", getattr(self, nm))
        a = self.albedo
        raise_at("decal_materials.albedo", a, (a < 0) | (a > 1), "must be in [0, 1]")
        ln = np.linalg.norm(self.normal.astype(np.float64), axis=-1)
        raise_at("decal_materials.normal", ln, np.abs(ln - 1) > UNIT_TOL, "normals must be unit length")
        r = self.roughness
        raise_at("decal_materials.roughness", r, (r < 0.02) | (r > 1), "must be in [0.02, 1]")
        m = self.metalness
        raise_at("decal_materials.metalness", m, (m < 0) | (m > 1), "must be in [0, 1]")


# field: (dtype, shape of one element); one table drives coercion, empty(), concat(), subset()
# and validate(), so a new Decals field cannot be forgotten in one of them.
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
class Decals(ItemArrays):
    FIELDS, PREFIX = _DECAL_FIELDS, "decals"
    center: np.ndarray  # (N,3) float64
    rotation: np.ndarray  # (N,3,3) float32, COLUMNS = local x,y,z in world
    half_extents: np.ndarray  # (N,3) float32
    layer: np.ndarray  # (N,) uint32
    weight: np.ndarray  # (N,) float32
    material: np.ndarray  # (N,) uint32
    opacity: np.ndarray  # (N,) float32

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
        self.check_fields()
        N = len(self)
        check_magnitude("decals.center", self.center)
        check_magnitude("decals.half_extents", self.half_extents)
        h = self.half_extents
        raise_at("decals.half_extents", h, h <= 0, "must be > 0")
        raise_at("decals.half_extents", h, h < MIN_HALF_EXTENT,
                 f"must be >= {MIN_HALF_EXTENT:g} (degenerate boxes are rejected)")
        R = self.rotation.astype(np.float64)
        if N:
            gram = np.einsum("nki,nkj->nij", R, R)
            err = np.abs(gram - np.eye(3)).max(axis=(1, 2))
            det = np.linalg.det(R)
            bad = (err > ORTHONORMAL_TOL) | (np.abs(det - 1.0) > ORTHONORMAL_TOL)
            raise_at("decals.rotation", self.rotation, bad,
                     f"must be orthonormal with det +1 (tolerance {ORTHONORMAL_TOL:g})")
        raise_at("decals.layer", self.layer, self.layer >= MAX_LAYERS,
                 f"unknown layer (must be < MAX_LAYERS = {MAX_LAYERS})")
        w = self.weight
        raise_at("decals.weight", w, ~(w > 0), "must be > 0")
        o = self.opacity
        raise_at("decals.opacity", o, (o < 0) | (o > 1), "must be in [0, 1]")
        raise_at("decals.material", self.material, self.material >= num_materials,
                 f"decal material index out of range (K = {num_materials})")
