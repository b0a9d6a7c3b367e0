"""software-bvh: a linear BVH over the items' AABBs, built on the GPU every frame and walked per
shading point in the gather shader, for decals and for lights: what acceleration-structure
culling is worth without the driver's structures (on GPUs without RT cores the driver traverses
on the shader cores too).

The tree is implicit and binary over the leaves in Morton order (a simpler relative of Karras'
2012 LBVH, whose splits follow the codes' highest differing bits): level 0 holds one leaf a
item, node j of level l + 1 is the union of nodes 2j and 2j + 1 of level l, up to one root. So
the shape depends only on the item count (fixed per frame), the shader walks it with a small
stack, and only the order comes from the codes.

Build, every frame, nothing on the host (passes "sort", "boxes", "build": frame/decals/..., frame/lights/...):
  sort:  the Morton codes of the items' box centres and their GPU radix sort (techniques/
         as_boxes.py GpuBoxes and techniques/gpu_sort.py: the codes and order ray-query's
         GPU path builds from);
  boxes: each item's padded AABB (ray-query's boxes and pads) as leaf j, in that order;
  build: one dispatch a level (shaders/bvh_build.comp), each node the min/max of its two
         children. The node boxes come from the true padded AABBs, never from quantised codes,
         so a coarse or degenerate Morton grid (far-from-origin items, boxes of size 0) only
         loosens the tree, it never loses an item.
Memory: about 2n nodes of 24 bytes, n order entries, the radix sort's 4 uints an item (keys and
values, twice) and its tile histograms.

Gather (shaders/bvh_walk.glsl): every leaf whose box holds p is a candidate for the exact test
(decal_inside / decal_eval, light_inside); candidates per true overlap measure only how loose the
leaf AABBs are (the same count as ray-query's aabb layout), the nodes visited measure the tree. Decals blend layered-wboit as they come, or `ordered` through ray-query's
k-buffer (shaders/include/kbuffer.glsl, param `k`; overflows are counted). The tree lives in
camera-relative world space and holds every item, so it finds items at reflection hits too.
With the frame's counters on, the nodes tested are summed too (stats: nodes_visited).

Moving scenes (motion host or gpu alike: everything comes from the frame's packed items on the
GPU): with update 'rebuild' (the default) every frame sorts again, so a moving frame costs what a
static one does. With update 'refit' a frame skips the sort (passes "boxes", "refit") and keeps the last rebuild's leaf order
(the set-up frame's, or every `rebuild_every` frames'): the leaf boxes and the levels are made
again from the moved items, so it finds the same candidates (a leaf is one item's box); what
changes is how many nodes a point visits as items leave their Morton neighbours (measured with
200 lights, half moving, 12 frames: 2 % fewer nodes than a rebuild, so on small motions the
implicit tree's fixed pairing matters more than the order).
"""
from __future__ import annotations

import numpy as np

from harness import gpu
from harness.constants import BOUNDED_FALLOFFS

from . import register
from .as_boxes import GpuBoxes, box_centres, decal_boxes, light_boxes, morton_order
from .base import Refusal, Technique, own_set
from .gpu_sort import MAX_KEYS
from .ray_query import KBUFFER_PARAM, PADS, UPDATE_PARAMS, VARIANT_BUILD, VARIANT_REFIT, RebuildOrRefit

BUILD_SHADER = "bvh_build.comp"
GROUP = 64  # local_size_x of shaders/bvh_build.comp
NODE_BYTES = 24  # min xyz, max xyz as float32
STATS_WORDS = 2  # nodes visited, 64 bits (shaders/bvh_walk.glsl BVH(end))


def level_sizes(n: int) -> list[int]:
    """Node counts per level, leaves first, up to one root (n = 0: one empty level)."""
    sizes = [int(n)]
    while sizes[-1] > 1:
        sizes.append((sizes[-1] + 1) // 2)
    return sizes


def node_count(n: int) -> int:
    return sum(level_sizes(n))


class _SoftwareBvh(RebuildOrRefit, Technique):
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": True}

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        if scene is None:
            return None
        n = scene.items(cls.kind)
        if n > MAX_KEYS:
            return Refusal(f"{cls.kind}/{cls.name}: {n} {cls.kind} are more keys than the GPU radix sort takes "
                           f"({MAX_KEYS}, one dispatch of tiles)")
        if device_info is not None:
            groups, most = (n + GROUP - 1) // GROUP, int(device_info.limits["max_compute_work_group_count_x"])
            if groups > most:  # the leaves' passes are one dispatch of an invocation an item
                return Refusal.of_device(f"{cls.kind}/{cls.name}: {n} {cls.kind} need {groups} workgroups of {GROUP} "
                                         f"in one dispatch, more than maxComputeWorkGroupCount[0] = {most} on "
                                         f"{device_info.name}")
            limit = int(device_info.limits["max_storage_buffer_range"])
            nbytes = NODE_BYTES * node_count(n)
            if nbytes > limit:
                return Refusal(f"{cls.kind}/{cls.name}: the tree of {n} {cls.kind} needs {nbytes} bytes, more than "
                               f"the device's storage buffer range ({limit} bytes on {device_info.name})")
        return None

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        ctx, own = self.ctx, frame.own
        self.n = n = len(frame.packed_decals if self.kind == "decals" else frame.packed_lights)
        self.sizes = level_sizes(n)
        firsts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        levels = np.stack([firsts, self.sizes], 1).astype(np.uint32)
        self.levels = own(ctx.array_buffer(levels))
        self.nodes = own(ctx.buffer(NODE_BYTES * max(node_count(n), 1), host_visible=False))
        self.order = own(ctx.buffer(4 * max(n, 1), host_visible=False))
        self.stats_buf = own(ctx.buffer(4 * STATS_WORDS))
        if n == 0:  # the gather returns before reading anything
            return
        # the set-up frame's Morton order, the GPU sort's bit for bit: a refit's order until a rebuild
        boxes = decal_boxes(frame.packed_decals, PADS) if self.kind == "decals" else light_boxes(frame.packed_lights,
                                                                                                  PADS)
        self.order.write(morton_order(box_centres(boxes)).astype(np.uint32))
        self.boxes = GpuBoxes(frame, self.owner, self.kind, "aabb", self.nodes, self.order, n, PADS,
                              sorts=VARIANT_BUILD in self.variants())
        spv = gpu.compile_file(BUILD_SHADER)
        self.layout, self.group = own_set(frame, self.owner, {BUILD_SHADER: spv}, 0, {"BvhNodes": self.nodes})
        self.pipeline = own(gpu.ComputePipeline(ctx, spv, [self.layout], push_bytes=16))
        self.pushes = [np.array([firsts[lv - 1], self.sizes[lv - 1], firsts[lv], self.sizes[lv]], np.uint32)
                       for lv in range(1, len(self.sizes))]

    def _record_levels(self, cmd):
        cmd.barrier()  # the leaves of the "boxes" pass
        for push in self.pushes:
            cmd.bind(self.pipeline, [self.group])
            cmd.push(self.pipeline, push)
            cmd.dispatch((int(push[3]) + GROUP - 1) // GROUP)
            cmd.barrier()

    def bindings(self):
        bvh = f"bvh_{self.kind[:-1]}_"  # the kind's BVH(name) (decals/software_bvh.glsl, lights/...)
        return {f"{bvh}Nodes": self.nodes, f"{bvh}Order": self.order, f"{bvh}Levels": self.levels,
                f"{bvh}Stats": self.stats_buf}

    def record_reset(self, cmd):
        cmd.fill(self.stats_buf, 0)

    def passes_before_shading(self):
        if self.n == 0:
            return []
        if self.variant == VARIANT_REFIT:  # named as ray-query's refit, which dynamic reports look for
            return [("boxes", self.boxes.record_records), ("refit", self._record_levels)]
        return [("sort", self.boxes.record_sort), ("boxes", self.boxes.record_records), ("build", self._record_levels)]

    def stats(self):
        s = self.stats_buf.read(np.uint32, STATS_WORDS)
        out = {}
        if self.frame.cfg.counters:
            out["nodes_visited"] = int(s[0]) + (int(s[1]) << 32)
        return out


@register
class SoftwareBvhDecals(_SoftwareBvh):
    name, kind = "software-bvh", "decals"
    description = ("decal AABBs in a linear BVH (Morton-ordered binary tree) built on the GPU every frame, "
                   "walked per shading point with a stack")
    blend_modes = ("layered-wboit", "ordered")
    gather_shader = "decals/software_bvh.glsl"
    params = {"k": KBUFFER_PARAM, **UPDATE_PARAMS}

    def bindings(self):
        # the k-buffer's overflow counters: pixels that dropped hits, hits dropped
        return {**super().bindings(), "SbvhdKbStats": self.kb_stats}

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        self.kb_stats = frame.own(self.ctx.buffer(8))

    def defines(self):
        return {**super().defines(), "SBVH_K": int(self.p["k"])}

    def record_reset(self, cmd):
        super().record_reset(cmd)
        cmd.fill(self.kb_stats, 0)

    def stats(self):
        out = super().stats()
        if self.frame.cfg.blend == "ordered":
            s = self.kb_stats.read(np.uint32, 2)
            out.update(kbuffer_overflow_pixels=int(s[0]), kbuffer_dropped=int(s[1]))
        return out


@register
class SoftwareBvhLights(_SoftwareBvh):
    name, kind = "software-bvh", "lights"
    description = ("light cut-off cubes in a linear BVH (Morton-ordered binary tree) built on the GPU every "
                   "frame, walked per shading point with a stack")
    falloffs = BOUNDED_FALLOFFS
    gather_shader = "lights/software_bvh.glsl"
    params = UPDATE_PARAMS
