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

from .accel import _BUILD_PREFERENCE, AccelerationStructure, _align, _raw_proc
from .context import BUFFER_USAGE_AS_BUILD_INPUT, BUFFER_USAGE_AS_STORAGE, Context, call, ffi, lib
from .errors import GpuError


class TriangleBlas(AccelerationStructure):
    """A BLAS of one triangle geometry (non-indexed float32 xyz vertices, stride 12 bytes)."""

    def _create(self, geometry_type, data, stride, geometry_flags, build, what):
        ctx = self.ctx
        raw = np.ascontiguousarray(data, dtype=np.float32).view(np.uint8).reshape(-1)
        self.input = self._buffer(max(raw.size, 64), BUFFER_USAGE_AS_BUILD_INPUT, True)
        if raw.size:
            self.input.write(raw)

        geom = self._geom = ffi.new("VkAccelerationStructureGeometryKHR*")
        geom.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR
        geom.geometryType = lib.VK_GEOMETRY_TYPE_TRIANGLES_KHR
        geom.flags = geometry_flags
        tri = geom.geometry.triangles
        tri.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR
        tri.vertexFormat = lib.VK_FORMAT_R32G32B32_SFLOAT
        tri.vertexData.deviceAddress = self.input.address
        tri.vertexStride = 12
        tri.maxVertex = max(3 * self.count - 1, 0)
        tri.indexType = lib.VK_INDEX_TYPE_NONE_KHR
        tri.indexData.deviceAddress = 0
        tri.transformData.deviceAddress = 0

        info = self._info = ffi.new("VkAccelerationStructureBuildGeometryInfoKHR*")
        info.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR
        info.type = lib.VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR
        info.flags = _BUILD_PREFERENCE[build]
        info.mode = lib.VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR
        info.geometryCount = 1
        info.pGeometries = geom

        sizes = ffi.new("VkAccelerationStructureBuildSizesInfoKHR*")
        sizes.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR
        counts = ffi.new("uint32_t[1]", [self.count])
        ctx.proc("vkGetAccelerationStructureBuildSizesKHR")(
            ctx.device, lib.VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, info, counts, sizes)
        self.size_bytes = int(sizes.accelerationStructureSize)
        self.scratch_bytes = int(sizes.buildScratchSize)

        self.storage = self._buffer(max(self.size_bytes, 256), BUFFER_USAGE_AS_STORAGE, False)
        create = ffi.new("VkAccelerationStructureCreateInfoKHR*")
        create.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR
        create.buffer = self.storage.handle
        create.offset = 0
        create.size = self.size_bytes
        create.type = lib.VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR
        self.handle = call(f"vkCreateAccelerationStructureKHR ({what})",
                           ctx.proc("vkCreateAccelerationStructureKHR"), ctx.device, create, ffi.NULL)

        addr_info = ffi.new("VkAccelerationStructureDeviceAddressInfoKHR*")
        addr_info.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR
        addr_info.accelerationStructure = self.handle
        get_addr = _raw_proc(ctx, "vkGetAccelerationStructureDeviceAddressKHR",
                             "PFN_vkGetAccelerationStructureDeviceAddressKHR")
        self.address = int(get_addr(ctx.device, addr_info))

        align = int(ctx.info.limits.get("min_scratch_offset_alignment", 256) or 1)
        self.scratch = self._buffer(max(self.scratch_bytes, 16) + align, 0, False)
        info.dstAccelerationStructure = self.handle
        info.scratchData.deviceAddress = _align(self.scratch.address, align)

        rng = self._range = ffi.new("VkAccelerationStructureBuildRangeInfoKHR*")
        rng.primitiveCount = self.count
        rng.primitiveOffset = 0
        rng.firstVertex = 0
        rng.transformOffset = 0
        self._ranges = ffi.new("VkAccelerationStructureBuildRangeInfoKHR*[1]", [rng])


def triangle_blas(ctx: Context, positions: np.ndarray, opaque: bool = True,
                  build: str = "fast_trace") -> TriangleBlas:
    """A BLAS of T triangles from (3T, 3) float32 de-indexed vertex positions (triangle t = rows
    3t..3t+2; primitive index = t). Not built yet: call build_now() or record_build(cmd)."""
    p = np.ascontiguousarray(positions, dtype=np.float32).reshape(-1, 3)
    if len(p) % 3:
        raise GpuError(f"triangle_blas: {len(p)} vertices is not a multiple of 3 (de-indexed triangle list)")
    if not np.all(np.isfinite(p)):
        raise GpuError("triangle_blas: vertex positions must be finite")
    flags = lib.VK_GEOMETRY_OPAQUE_BIT_KHR if opaque else 0
    return TriangleBlas(ctx, "bottom", lib.VK_GEOMETRY_TYPE_TRIANGLES_KHR, p, len(p) // 3, 12, flags, build,
                        f"a BLAS of {len(p) // 3} triangles")
