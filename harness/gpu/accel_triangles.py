"""Bottom-level acceleration structures over triangles (the scene, for ray-traced reflections),
in the style of accel.py:

    blas = triangle_blas(ctx, positions)        # (3T, 3) float32, de-indexed: triangle t = rows 3t..3t+2
    tlas = instance_tlas(ctx, instance_records(IDENTITY_3x4, blas))
    blas.build_now(); tlas.build_now()          # or record_build(cmd) + barrier

Primitive index in a ray query (rayQueryGetIntersectionPrimitiveIndexEXT) = triangle index t,
whatever order the builder uses internally: the index is the triangle's position in the input.
Triangles are OPAQUE by default (closest-hit queries need no candidate processing) and carry no
index buffer (VK_INDEX_TYPE_NONE_KHR). Degenerate triangles are allowed (they are never hit);
positions must be finite.
"""
from __future__ import annotations

import numpy as np

from .accel import AccelerationStructure
from .binding import lib
from .context import Context
from .errors import GpuError


def triangle_blas(ctx: Context, positions: np.ndarray, opaque: bool = True,
                  build: str = "fast_trace") -> AccelerationStructure:
    """A BLAS of T triangles from (3T, 3) float32 de-indexed vertex positions (triangle t = rows
    3t..3t+2; primitive index = t). Not built yet: call build_now() or record_build(cmd)."""
    p = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1, 3)
    if len(p) % 3:
        raise GpuError(f"triangle_blas: {len(p)} vertices is not a multiple of 3 (de-indexed triangle list)")
    if not np.all(np.isfinite(p)):
        raise GpuError("triangle_blas: vertex positions must be finite")
    flags = lib.VK_GEOMETRY_OPAQUE_BIT_KHR if opaque else 0
    return AccelerationStructure(ctx, "bottom", lib.VK_GEOMETRY_TYPE_TRIANGLES_KHR, p, len(p) // 3, 12, flags, build,
                        f"a BLAS of {len(p) // 3} triangles")
