"""Ray-tracing pipelines (VK_KHR_ray_tracing_pipeline) with their shader binding table: one
ray-generation shader, miss shaders, and hit groups: procedural ones (intersection + any-hit
[+ closest-hit]) for enumerating AABBs, and triangle ones (closest-hit [+ any-hit], no
intersection shader; HitGroup(triangles=True)) for rays against triangle geometry (reflections).

Facts this file relies on (shared/design/vulkan-stack.md, "Ray-tracing pipelines for
enumeration" and the package traps): the package's VK_* constants and default sTypes of the RT
structs are wrong, so every struct is built with ffi.new and sType / enums from `vk.lib`, and
the create / handle functions go through their raw function pointers; unused shader slots are
VK_SHADER_UNUSED_KHR (0xFFFFFFFF) explicitly; SBT record stride = handle size rounded up to
shaderGroupHandleAlignment, each region starts on shaderGroupBaseAlignment (the buffer is
over-allocated and its device address rounded up); lavapipe compiles the pipeline inside the
first vkCmdTraceRaysKHR (~150 ms cold): warm up before timing.

    pipe = RayTracingPipeline(ctx, raygen_spv, [miss_spv], [HitGroup(intersection=..., any_hit=...)],
                              set_layouts)
    cmd.bind(pipe, groups)            # Commands.bind works: pipe has bind_point / layout / handle
    trace_rays(cmd, pipe, width, height)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .accel import _align, _raw_proc
from .binding import BUFFER_USAGE_SBT, ffi, lib
from .context import Context
from .errors import GpuError
from .pipelines import SetLayout, _Pipeline, _shader_module

SHADER_UNUSED = 0xFFFFFFFF  # VK_SHADER_UNUSED_KHR


@dataclass
class HitGroup:
    """A hit group: SPIR-V of its shaders; any of them may be None. Procedural (AABB geometry,
    the default) needs an intersection shader; triangles=True (triangle geometry: the built-in
    intersection) must have none."""
    intersection: bytes | None = None
    any_hit: bytes | None = None
    closest_hit: bytes | None = None
    triangles: bool = False


@dataclass(frozen=True)
class SbtLayout:
    """Where each region of a shader binding table lies, in bytes from an aligned base."""
    handle_size: int
    stride: int            # record stride (every region: one handle per record, no user data)
    raygen_offset: int
    raygen_size: int       # raygen: size == stride (one record)
    miss_offset: int
    miss_size: int
    hit_offset: int
    hit_size: int
    total: int             # bytes from the aligned base to the end of the last region
    base_alignment: int


def sbt_layout(handle_size: int, handle_alignment: int, base_alignment: int, n_miss: int, n_hit: int) -> SbtLayout:
    """The SBT layout for one raygen record, `n_miss` miss records and `n_hit` hit-group records:
    stride = handle size rounded up to the handle alignment, each region starts on the base
    alignment (offsets are from a base address that is itself base-aligned)."""
    if handle_size <= 0 or handle_alignment <= 0 or base_alignment <= 0:
        raise GpuError(f"sbt_layout: bad handle size / alignments {handle_size}/{handle_alignment}/{base_alignment}")
    stride = _align(handle_size, handle_alignment)
    rg_off, rg_size = 0, stride
    miss_off = _align(rg_off + rg_size, base_alignment)
    miss_size = n_miss * stride
    hit_off = _align(miss_off + miss_size, base_alignment)
    hit_size = n_hit * stride
    return SbtLayout(handle_size, stride, rg_off, rg_size, miss_off, miss_size, hit_off, hit_size,
                     hit_off + hit_size, base_alignment)


class RayTracingPipeline(_Pipeline):
    """A ray-tracing pipeline and its shader binding table: group 0 = raygen, then the miss
    shaders (miss index i = group 1 + i), then the hit groups (hit group j = SBT hit record j,
    selected by instance sbt offset + traceRayEXT's sbtRecordOffset + geometry index x
    sbtRecordStride). The record's group type must match the geometry the ray hits (procedural
    for AABBs, triangles for triangles): a mismatch is undefined behaviour."""
    bind_point = lib.VK_PIPELINE_BIND_POINT_RAY_TRACING_KHR

    def __init__(self, ctx: Context, raygen: bytes, miss: list[bytes], hit_groups: list[HitGroup],
                 set_layouts: list[SetLayout], push_bytes: int = 0, max_recursion: int = 1, name: str = "rt"):
        ctx.require("ray_tracing_pipeline")
        rt = ctx.info.rt_properties
        if max_recursion > rt.get("max_recursion", 1):
            raise GpuError(f"{name}: recursion depth {max_recursion} exceeds the device's {rt.get('max_recursion')}")
        self.ctx, self.name = ctx, name
        self.handle = None
        self.sbt = None
        self._make_layout(ctx, set_layouts, push_bytes)
        modules, keep = [], []
        try:
            stages, groups = [], []

            def stage(spv, bit):
                if spv is None:
                    return SHADER_UNUSED
                mod = _shader_module(ctx, spv)
                modules.append(mod)
                s = ffi.new("VkPipelineShaderStageCreateInfo*")
                s.sType = lib.VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO
                s.stage = bit
                s.module = mod
                s.pName = entry
                stages.append(s)
                return len(stages) - 1

            def group(kind, general=SHADER_UNUSED, closest=SHADER_UNUSED, any_hit=SHADER_UNUSED,
                      intersection=SHADER_UNUSED):
                g = ffi.new("VkRayTracingShaderGroupCreateInfoKHR*")
                g.sType = lib.VK_STRUCTURE_TYPE_RAY_TRACING_SHADER_GROUP_CREATE_INFO_KHR
                g.type = kind
                g.generalShader, g.closestHitShader = general, closest
                g.anyHitShader, g.intersectionShader = any_hit, intersection
                groups.append(g)

            entry = ffi.new("char[]", b"main")
            keep.append(entry)
            general = lib.VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR
            group(general, general=stage(raygen, lib.VK_SHADER_STAGE_RAYGEN_BIT_KHR))
            for m in miss:
                group(general, general=stage(m, lib.VK_SHADER_STAGE_MISS_BIT_KHR))
            for j, hg in enumerate(hit_groups):
                if hg.triangles:
                    if hg.intersection is not None:
                        raise GpuError(f"{name}: hit group {j} is a triangle hit group: it takes no intersection "
                                       "shader (triangles use the built-in intersection)")
                    kind = lib.VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR
                elif hg.intersection is None:
                    raise GpuError(f"{name}: hit group {j}: a procedural hit group needs an intersection shader")
                else:
                    kind = lib.VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR
                group(kind,
                      intersection=stage(hg.intersection, lib.VK_SHADER_STAGE_INTERSECTION_BIT_KHR),
                      any_hit=stage(hg.any_hit, lib.VK_SHADER_STAGE_ANY_HIT_BIT_KHR),
                      closest=stage(hg.closest_hit, lib.VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR))
            stage_arr = ffi.new("VkPipelineShaderStageCreateInfo[]", [s[0] for s in stages])
            group_arr = ffi.new("VkRayTracingShaderGroupCreateInfoKHR[]", [g[0] for g in groups])
            info = ffi.new("VkRayTracingPipelineCreateInfoKHR*")
            info.sType = lib.VK_STRUCTURE_TYPE_RAY_TRACING_PIPELINE_CREATE_INFO_KHR
            info.stageCount, info.pStages = len(stages), stage_arr
            info.groupCount, info.pGroups = len(groups), group_arr
            info.maxPipelineRayRecursionDepth = max_recursion
            info.layout = self.layout
            out = ffi.new("VkPipeline[1]")
            create = _raw_proc(ctx, "vkCreateRayTracingPipelinesKHR", "PFN_vkCreateRayTracingPipelinesKHR")
            res = create(ctx.device, ffi.NULL, ctx.pipeline_cache, 1, info, ffi.NULL, out)
            if res != lib.VK_SUCCESS:
                raise GpuError(f"vkCreateRayTracingPipelinesKHR ({name}) failed with VkResult {res}")
            self.handle = out[0]
            self.group_count = len(groups)
            self.n_miss, self.n_hit = len(miss), len(hit_groups)
            self._make_sbt()
        except BaseException:
            self._destroy()
            raise
        finally:
            for mod in modules:
                lib.vkDestroyShaderModule(ctx.device, mod, ffi.NULL)
        ctx._track(self)

    def _make_sbt(self):
        ctx, rt = self.ctx, self.ctx.info.rt_properties
        hs = int(rt["handle_size"])
        lay = self.sbt_layout = sbt_layout(hs, int(rt["handle_alignment"]), int(rt["base_alignment"]),
                                           self.n_miss, self.n_hit)
        n = self.group_count
        data = ffi.new(f"uint8_t[{n * hs}]")
        get = _raw_proc(ctx, "vkGetRayTracingShaderGroupHandlesKHR", "PFN_vkGetRayTracingShaderGroupHandlesKHR")
        res = get(ctx.device, self.handle, 0, n, n * hs, data)
        if res != lib.VK_SUCCESS:
            raise GpuError(f"vkGetRayTracingShaderGroupHandlesKHR ({self.name}) failed with VkResult {res}")
        handles = np.frombuffer(ffi.buffer(data), np.uint8).reshape(n, hs)
        table = np.zeros(lay.total, np.uint8)
        table[lay.raygen_offset:lay.raygen_offset + hs] = handles[0]
        for i in range(self.n_miss):
            o = lay.miss_offset + i * lay.stride
            table[o:o + hs] = handles[1 + i]
        for j in range(self.n_hit):
            o = lay.hit_offset + j * lay.stride
            table[o:o + hs] = handles[1 + self.n_miss + j]
        # Over-allocate so the base address can be rounded up to the base alignment.
        self.sbt = ctx.buffer(lay.total + lay.base_alignment, BUFFER_USAGE_SBT, host_visible=True)
        base = _align(self.sbt.address, lay.base_alignment)
        self.sbt.write(table, offset=base - self.sbt.address)
        regions = self._regions = ffi.new("VkStridedDeviceAddressRegionKHR[4]")
        regions[0].deviceAddress, regions[0].stride, regions[0].size = base + lay.raygen_offset, lay.raygen_size, lay.raygen_size
        if self.n_miss:
            regions[1].deviceAddress, regions[1].stride, regions[1].size = base + lay.miss_offset, lay.stride, lay.miss_size
        if self.n_hit:
            regions[2].deviceAddress, regions[2].stride, regions[2].size = base + lay.hit_offset, lay.stride, lay.hit_size
        # regions[3] (callable) stays empty: address 0, stride 0, size 0

    def _destroy(self):
        if self.sbt is not None:
            self.sbt.release()
            self.sbt = None
        if self.handle is not None:
            lib.vkDestroyPipeline(self.ctx.device, self.handle, ffi.NULL)
            self.handle = None
        lib.vkDestroyPipelineLayout(self.ctx.device, self.layout, ffi.NULL)


def trace_rays(cmd, pipeline: RayTracingPipeline, width: int, height: int, depth: int = 1):
    """Record vkCmdTraceRaysKHR(width x height x depth) with `pipeline`'s SBT (bind it first)."""
    if not (width and height and depth):
        return
    cmd.keep.append(pipeline)
    r = pipeline._regions
    cmd.ctx.proc("vkCmdTraceRaysKHR")(cmd.handle, ffi.addressof(r, 0), ffi.addressof(r, 1), ffi.addressof(r, 2),
                                      ffi.addressof(r, 3), int(width), int(height), int(depth))
