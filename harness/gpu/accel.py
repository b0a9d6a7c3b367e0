"""Acceleration structures (VK_KHR_acceleration_structure): bottom-level structures over AABBs and
top-level structures over instances, built on the device, either once (`build_now`) or recorded
into a frame's command buffer (`record_build`) so the build is timed with the frame.

Facts this file relies on (shared/design/vulkan-stack.md): extension functions come from
vkGetDeviceProcAddr (ctx.proc); build sizes need our own, properly typed out-struct; constants
come from `vk.lib`; the device-address query must go through the raw function pointer (the
wrapper returns the info struct); lavapipe's BVH builder keeps input order, so callers sort their
primitives spatially first (`morton_order`); never use NaN to disable a primitive.

Everything above this package sees numpy arrays:
    blas = aabb_blas(ctx, aabbs)                   # (N, 6) float32: min xyz, max xyz
    tlas = instance_tlas(ctx, instance_records(transforms, blas, custom_index=ids))
    cmd: blas.record_build(cmd); cmd.barrier(); tlas.record_build(cmd)
    BindGroup(layout, {0: tlas})                   # descriptor kind 'accel'
"""
from __future__ import annotations

import numpy as np

from .binding import BUFFER_USAGE_AS_BUILD_INPUT, BUFFER_USAGE_AS_STORAGE, call, ffi, lib
from .context import Context
from .errors import GpuError, UnsupportedError
from .resources import Resource

# VkAccelerationStructureInstanceKHR, bytes identical to the C struct (64 bytes):
# m = row-major 3x4 transform, a = customIndex (24 bits) | mask << 24,
# b = sbtRecordOffset (24 bits) | flags << 24, ref = BLAS device address.
INSTANCE_DTYPE = np.dtype([("m", "<f4", 12), ("a", "<u4"), ("b", "<u4"), ("ref", "<u8")])
MAX_CUSTOM_INDEX = (1 << 24) - 1

INSTANCE_FLAGS = {
    "cull_disable": lib.VK_GEOMETRY_INSTANCE_TRIANGLE_FACING_CULL_DISABLE_BIT_KHR,
    "force_opaque": lib.VK_GEOMETRY_INSTANCE_FORCE_OPAQUE_BIT_KHR,
    "force_no_opaque": lib.VK_GEOMETRY_INSTANCE_FORCE_NO_OPAQUE_BIT_KHR,
}
_BUILD_PREFERENCE = {"fast_trace": lib.VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_TRACE_BIT_KHR,
                     "fast_build": lib.VK_BUILD_ACCELERATION_STRUCTURE_PREFER_FAST_BUILD_BIT_KHR}


def _raw_proc(ctx: Context, name: str, pfn: str):
    """The raw cffi function pointer of a device function (for calls whose wrapper is wrong)."""
    ptr = lib.vkGetDeviceProcAddr(ctx.device, name.encode())
    if ptr == ffi.NULL:
        raise UnsupportedError(f"{name} is not available on {ctx.info.name}: its extension is not enabled")
    return ffi.cast(pfn, ptr)


def _align(x: int, a: int) -> int:
    a = max(int(a), 1)
    return (int(x) + a - 1) // a * a


class AccelerationStructure(Resource):
    """One built (or buildable) acceleration structure with its storage, input and scratch buffers.

    Attributes: `handle` (VkAccelerationStructureKHR, what a BindGroup 'accel' binding takes),
    `address` (its device address, what an instance's `ref` holds), `level` ('bottom'|'top'),
    `count` (primitives or instances), `size_bytes` / `scratch_bytes`.
    """

    def __init__(self, ctx: Context, level: str, geometry_type: int, data: np.ndarray, count: int,
                 stride: int, geometry_flags: int, build: str, what: str, allow_update: bool = False):
        ctx.require("acceleration_structure")
        if build not in _BUILD_PREFERENCE:
            raise GpuError(f"build preference {build!r}: must be one of {', '.join(_BUILD_PREFERENCE)}")
        self.ctx, self.level, self.count = ctx, level, int(count)
        self.allow_update = bool(allow_update)
        self._buffers = []
        self.handle = None
        lim = ctx.info.limits
        limit = lim.get("max_primitive_count" if level == "bottom" else "max_instance_count")
        if limit is not None and self.count > limit:
            raise GpuError(f"{what}: {self.count} {'primitives' if level == 'bottom' else 'instances'} exceed "
                           f"the device's limit of {limit} ({ctx.info.name})")
        try:
            self._create(geometry_type, data, stride, geometry_flags, build, what)
        except BaseException:
            self._destroy()
            raise
        ctx._track(self)

    # -- creation ----------------------------------------------------------------------------------
    def _buffer(self, size: int, usage: int, host_visible: bool):
        buf = self.ctx.buffer(size, usage, host_visible)
        self._buffers.append(buf)
        return buf

    def _create(self, geometry_type, data, stride, geometry_flags, build, what):
        ctx = self.ctx
        as_type = (lib.VK_ACCELERATION_STRUCTURE_TYPE_BOTTOM_LEVEL_KHR if self.level == "bottom"
                   else lib.VK_ACCELERATION_STRUCTURE_TYPE_TOP_LEVEL_KHR)
        raw = np.ascontiguousarray(data).view(np.uint8).reshape(-1)
        # The input buffer (at least 16 bytes, so a zero-count build still has a valid address).
        self.input = self._buffer(max(raw.size, 64), BUFFER_USAGE_AS_BUILD_INPUT, True)
        if raw.size:
            self.input.write(raw)

        geom = self._geom = ffi.new("VkAccelerationStructureGeometryKHR*")
        geom.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_KHR
        geom.geometryType = geometry_type
        geom.flags = geometry_flags
        if geometry_type == lib.VK_GEOMETRY_TYPE_AABBS_KHR:
            geom.geometry.aabbs.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_AABBS_DATA_KHR
            geom.geometry.aabbs.data.deviceAddress = self.input.address
            geom.geometry.aabbs.stride = stride
        elif geometry_type == lib.VK_GEOMETRY_TYPE_TRIANGLES_KHR:
            # Non-indexed float32 xyz vertices: triangle t = vertices 3t..3t+2.
            tri = geom.geometry.triangles
            tri.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_TRIANGLES_DATA_KHR
            tri.vertexFormat = lib.VK_FORMAT_R32G32B32_SFLOAT
            tri.vertexData.deviceAddress = self.input.address
            tri.vertexStride = stride
            tri.maxVertex = max(3 * self.count - 1, 0)
            tri.indexType = lib.VK_INDEX_TYPE_NONE_KHR
        else:
            geom.geometry.instances.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_GEOMETRY_INSTANCES_DATA_KHR
            geom.geometry.instances.arrayOfPointers = 0
            geom.geometry.instances.data.deviceAddress = self.input.address

        info = self._info = ffi.new("VkAccelerationStructureBuildGeometryInfoKHR*")
        info.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_GEOMETRY_INFO_KHR
        info.type = as_type
        info.flags = _BUILD_PREFERENCE[build] | (
            lib.VK_BUILD_ACCELERATION_STRUCTURE_ALLOW_UPDATE_BIT_KHR if self.allow_update else 0)
        info.mode = lib.VK_BUILD_ACCELERATION_STRUCTURE_MODE_BUILD_KHR
        info.geometryCount = 1
        info.pGeometries = geom

        sizes = ffi.new("VkAccelerationStructureBuildSizesInfoKHR*")
        sizes.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_BUILD_SIZES_INFO_KHR
        counts = ffi.new("uint32_t[1]", [self.count])
        ctx.proc("vkGetAccelerationStructureBuildSizesKHR")(
            ctx.device, lib.VK_ACCELERATION_STRUCTURE_BUILD_TYPE_DEVICE_KHR, info, counts, sizes)
        self.size_bytes = int(sizes.accelerationStructureSize)
        # one scratch buffer serves both: a refit (update) needs at most updateScratchSize
        self.scratch_bytes = int(max(sizes.buildScratchSize, sizes.updateScratchSize if self.allow_update else 0))

        self.storage = self._buffer(max(self.size_bytes, 256), BUFFER_USAGE_AS_STORAGE, False)
        create = ffi.new("VkAccelerationStructureCreateInfoKHR*")
        create.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_CREATE_INFO_KHR
        create.buffer = self.storage.handle
        create.offset = 0
        create.size = self.size_bytes
        create.type = as_type
        self.handle = call(f"vkCreateAccelerationStructureKHR ({what})",
                           ctx.proc("vkCreateAccelerationStructureKHR"), ctx.device, create, ffi.NULL)

        addr_info = ffi.new("VkAccelerationStructureDeviceAddressInfoKHR*")
        addr_info.sType = lib.VK_STRUCTURE_TYPE_ACCELERATION_STRUCTURE_DEVICE_ADDRESS_INFO_KHR
        addr_info.accelerationStructure = self.handle
        get_addr = _raw_proc(ctx, "vkGetAccelerationStructureDeviceAddressKHR",
                             "PFN_vkGetAccelerationStructureDeviceAddressKHR")
        self.address = int(get_addr(ctx.device, addr_info))

        # Scratch: its device address must be a multiple of minAccelerationStructureScratchOffsetAlignment.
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
        self._update_info = None
        if self.allow_update:  # the same build, in update mode, from itself into itself
            up = self._update_info = ffi.new("VkAccelerationStructureBuildGeometryInfoKHR*")
            ffi.memmove(up, info, ffi.sizeof("VkAccelerationStructureBuildGeometryInfoKHR"))
            up.mode = lib.VK_BUILD_ACCELERATION_STRUCTURE_MODE_UPDATE_KHR
            up.srcAccelerationStructure = self.handle

    # -- building ----------------------------------------------------------------------------------
    def record_build(self, cmd):
        """Record this structure's (re)build into `cmd`. The caller puts a memory barrier between it
        and the commands that read the structure (Commands.barrier() is a full barrier)."""
        cmd.keep.append(self)
        self.ctx.proc("vkCmdBuildAccelerationStructuresKHR")(cmd.handle, 1, self._info, self._ranges)

    def record_refit(self, cmd):
        """Record an update of the last build from the current input (same count; a refit: the
        tree's topology stays, its boxes follow the input). Needs allow_update and one build first."""
        if self._update_info is None:
            raise GpuError("record_refit: the structure was not created with allow_update=True")
        cmd.keep.append(self)
        self.ctx.proc("vkCmdBuildAccelerationStructuresKHR")(cmd.handle, 1, self._update_info, self._ranges)

    def build_now(self):
        """Build once, now (submits and waits)."""
        with self.ctx.one_shot() as cmd:
            self.record_build(cmd)
            cmd.barrier()
        return self

    def update_input(self, data: np.ndarray):
        """Overwrite the input (AABBs or instances; the count stays) for the next build."""
        raw = np.ascontiguousarray(data).view(np.uint8).reshape(-1)
        if raw.size > self.input.size:
            raise GpuError(f"update_input: {raw.size} bytes exceed the {self.input.size}-byte input buffer")
        self.input.write(raw)

    def _destroy(self):
        if self.handle is not None:
            self.ctx.proc("vkDestroyAccelerationStructureKHR")(self.ctx.device, self.handle, ffi.NULL)
            self.handle = None
        for b in reversed(self._buffers):
            b.release()
        self._buffers = []


def aabb_blas(ctx: Context, aabbs: np.ndarray, opaque: bool = False, no_duplicate_any_hit: bool = True,
              build: str = "fast_trace", allow_update: bool = False) -> AccelerationStructure:
    """A bottom-level structure of one geometry of N AABBs ((N, 6) float32: min xyz, max xyz), in
    the given order (primitive index = row). Not built yet: call build_now() or record_build(cmd).
    Rows must be finite with min <= max (a NaN row breaks lavapipe's whole structure)."""
    a = np.ascontiguousarray(aabbs, dtype=np.float32).reshape(-1, 6)
    if not np.all(np.isfinite(a)):
        raise GpuError("aabb_blas: AABBs must be finite (a NaN/inf box breaks the structure); compact the arrays")
    if np.any(a[:, :3] > a[:, 3:]):
        raise GpuError("aabb_blas: an AABB has min > max")
    flags = (lib.VK_GEOMETRY_OPAQUE_BIT_KHR if opaque else 0) | \
        (lib.VK_GEOMETRY_NO_DUPLICATE_ANY_HIT_INVOCATION_BIT_KHR if no_duplicate_any_hit else 0)
    return AccelerationStructure(ctx, "bottom", lib.VK_GEOMETRY_TYPE_AABBS_KHR, a, len(a), 24, flags, build,
                                 f"a BLAS of {len(a)} AABBs", allow_update)


def instance_tlas(ctx: Context, instances: np.ndarray, build: str = "fast_trace",
                  allow_update: bool = False) -> AccelerationStructure:
    """A top-level structure over instance records (INSTANCE_DTYPE, see `instance_records`); zero
    instances give a valid, empty structure (a descriptor that is never traversed)."""
    inst = np.ascontiguousarray(instances)
    if inst.dtype != INSTANCE_DTYPE:
        raise GpuError(f"instance_tlas: instances must have dtype INSTANCE_DTYPE, not {inst.dtype}")
    return AccelerationStructure(ctx, "top", lib.VK_GEOMETRY_TYPE_INSTANCES_KHR, inst, len(inst), 0, 0, build,
                                 f"a TLAS of {len(inst)} instances", allow_update)


def instance_records(transforms: np.ndarray, blas: AccelerationStructure, custom_index=None, mask: int = 0xFF,
                     sbt_offset: int = 0, flags: int = 0) -> np.ndarray:
    """Instance records for `instance_tlas`: transforms (N, 3, 4) (object -> world, row-major 3x4;
    (3, 4) broadcasts), all instancing `blas`; custom_index (N,) < 2**24 (default 0..N-1)."""
    t = np.asarray(transforms, dtype=np.float32)
    if t.shape == (3, 4):
        t = t[None]
    if t.ndim != 3 or t.shape[1:] != (3, 4):
        raise GpuError(f"instance_records: transforms must be (N, 3, 4), not {t.shape}")
    n = len(t)
    if not np.all(np.isfinite(t)):
        raise GpuError("instance_records: transforms must be finite")
    ci = np.arange(n, dtype=np.int64) if custom_index is None else np.asarray(custom_index, np.int64).reshape(-1)
    if ci.shape != (n,):
        raise GpuError(f"instance_records: custom_index must have {n} entries, not {ci.shape}")
    if n and (ci.min() < 0 or ci.max() > MAX_CUSTOM_INDEX):
        raise GpuError(f"instance_records: custom indices must be in [0, {MAX_CUSTOM_INDEX}] (24 bits); "
                       f"got up to {int(ci.max())}: split the instances over several structures")
    if not (0 <= mask <= 0xFF and 0 <= sbt_offset <= MAX_CUSTOM_INDEX and 0 <= flags <= 0xFF):
        raise GpuError("instance_records: mask and flags must fit 8 bits, sbt_offset 24 bits")
    out = np.zeros(n, INSTANCE_DTYPE)
    out["m"] = t.reshape(n, 12)
    out["a"] = (ci.astype(np.uint32) & MAX_CUSTOM_INDEX) | np.uint32(mask << 24)
    out["b"] = np.uint32(sbt_offset | (flags << 24))
    out["ref"] = np.uint64(blas.address)
    return out


IDENTITY_3x4 = np.eye(3, 4, dtype=np.float32)


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """10-bit integers -> 30-bit with two zero bits between every bit (Morton interleave)."""
    v = v.astype(np.uint64) & np.uint64(0x3FF)
    v = (v | (v << np.uint64(16))) & np.uint64(0x030000FF)
    v = (v | (v << np.uint64(8))) & np.uint64(0x0300F00F)
    v = (v | (v << np.uint64(4))) & np.uint64(0x030C30C3)
    v = (v | (v << np.uint64(2))) & np.uint64(0x09249249)
    return v


def morton_codes(points: np.ndarray) -> np.ndarray:
    """30-bit Morton codes of (N, 3) points, quantised over their own bounding box."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, np.uint64)
    lo, hi = p.min(0), p.max(0)
    q = np.clip((p - lo) / np.maximum(hi - lo, 1e-30) * 1023.0 + 0.5, 0, 1023).astype(np.uint64)
    return (_spread_bits(q[:, 0]) << np.uint64(2)) | (_spread_bits(q[:, 1]) << np.uint64(1)) | _spread_bits(q[:, 2])


def morton_order(points: np.ndarray) -> np.ndarray:
    """Indices that sort (N, 3) points along a Z-order curve (stable: ties keep input order)."""
    return np.argsort(morton_codes(points), kind="stable")
