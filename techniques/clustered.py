"""clustered: Olsson et al. 2012 clustered shading, for decals and for lights.

A froxel grid (screen tiles of `tile` pixels times `slices` exponential depth slices between
the camera's near and far planes) is built every frame on the GPU:
  - "binning": one invocation per item (decal oriented box / light cut-off cube) projects its
    8 corners with frame.view_proj and appends its index with atomicAdd to every cluster its
    screen rectangle x depth-slice range covers (conservative: margins of 1 pixel and 1e-3
    relative depth; a box reaching in front of the near plane gets the whole screen for its
    slices). Each cluster has a fixed-capacity list (`capacity` entries); its count keeps
    counting past capacity, so overflow is measured (stats: dropped entries, overflowing
    clusters), never silent.
  - "sort": each cluster's stored entries are sorted by ascending index (lists of <= 64 by an
    insertion sort per invocation, longer ones by a bitonic sort per workgroup in shared
    memory up to capacity 4096, beyond that by the insertion sort), so the
    shading walk visits decals in (layer, weight, index) order: `ordered` blending is exact.
The shading pass finds the pixel's cluster from its tile and the view depth of its position.
The binning and sort shaders (shaders/clustered_bin.comp, clustered_sort.comp) and the grid
maths (shaders/clustered_common.glsl) are shared by both kinds; ITEM_KIND picks the items.
"""
from __future__ import annotations

import math

import numpy as np

from harness import gpu
from harness.constants import BOUNDED_FALLOFFS
from harness.layout import CLUSTER_GRID, ITEM_KINDS

from . import register
from .base import Param, Refusal, SceneSize, StructureTechnique, Technique, list_stats, own_set

BIN_GROUP = 64         # local_size_x of shaders/clustered_bin.comp: one invocation per item
SORT_GROUP = 64        # local_size_x of shaders/clustered_sort.comp
SORT_SMALL_MAX = 64     # lists up to this long are insertion-sorted by one invocation
SORT_SHARED_MAX = 4096  # longest list the shared-memory bitonic sort holds (16 KiB)


def grid_size(width: int, height: int, tile: int, slices: int) -> tuple[int, int, int]:
    """(tiles across, tiles down, clusters) of the froxel grid of a width x height frame."""
    tiles_x, tiles_y = (width + tile - 1) // tile, (height + tile - 1) // tile
    return tiles_x, tiles_y, tiles_x * tiles_y * slices


def lists_refusal(kind: str, params: dict, device_info, scene: SceneSize | None) -> Refusal | None:
    """Why the cluster lists of this frame fit no storage buffer of the device, or None."""
    if device_info is None or scene is None:
        return None
    clusters = grid_size(scene.width, scene.height, params["tile"], params["slices"])[2]
    capacity, limit = params["capacity"], int(device_info.limits["max_storage_buffer_range"])
    if clusters * capacity * 4 <= limit:
        return None
    return Refusal(f"{kind}/clustered: {clusters} clusters x capacity {capacity} x 4 bytes exceeds the device's "
                   f"storage buffer range ({limit} bytes): lower capacity or slices, or raise tile")


class ClusteredGrid:
    """The froxel grid, its buffers and the binning + sort passes for one item kind.
    Usable by any technique that wants clustered lists of decals or lights."""

    def __init__(self, technique: Technique, kind: str, tile: int, slices: int, capacity: int):
        frame, ctx = technique.frame, technique.ctx
        self.frame, self.ctx, self.kind = frame, ctx, kind
        cam = frame.scene.camera
        self.tile, self.slices, self.capacity = tile, slices, capacity
        self.tiles_x, self.tiles_y, self.num_clusters = grid_size(frame.width, frame.height, tile, slices)
        self.num_items = len(frame.scene.decals) if kind == "decals" else len(frame.scene.lights)
        near, far = float(cam.near), float(cam.far)
        u = np.zeros(1, CLUSTER_GRID)
        u["fwd_near"] = (*cam.view_rotation()[2], near)
        u["slicing"][:, :3] = far, slices / math.log(far / near), math.log(near)
        u["dims"] = (self.tiles_x, self.tiles_y, slices, tile)
        small_max = capacity if capacity > SORT_SHARED_MAX else min(capacity, SORT_SMALL_MAX)
        u["cap"][:, :3] = capacity, self.num_clusters, small_max
        self.grid_np = u
        self.grid = frame.own(ctx.uniform_buffer(u))
        self.counts = frame.own(ctx.buffer(self.num_clusters * 4, host_visible=False))
        self.lists = frame.own(ctx.buffer(self.num_clusters * capacity * 4, host_visible=False))
        bin_spv = gpu.compile_file("clustered_bin.comp", {"ITEM_KIND": ITEM_KINDS[kind]})
        # Sort: lists of <= small_max entries by an insertion sort per invocation; longer ones
        # (capacity 65..4096) by a bitonic sort per workgroup in shared memory. The large variant is
        # compiled always (so a SPIR-V cache warmed with default parameters holds it), built only
        # when some list can be longer than small_max.
        small_spv = gpu.compile_file("clustered_sort.comp", {"SORT_LARGE": 0})
        large_spv = gpu.compile_file("clustered_sort.comp", {"SORT_LARGE": 1})
        self.layout, self.group = own_set(frame, technique.owner, {
            "clustered_bin.comp": bin_spv, "clustered_sort.comp": small_spv}, 1,
            {"ClusterGridBlock": self.grid, "ClusterCounts": self.counts, "ClusterLists": self.lists})
        layouts = [frame.frame_layout, self.layout]
        self.bin_pipeline = frame.own(gpu.ComputePipeline(ctx, bin_spv, layouts))
        self.sort_small = frame.own(gpu.ComputePipeline(ctx, small_spv, layouts))
        self.sort_large = frame.own(gpu.ComputePipeline(ctx, large_spv, layouts)) if capacity > small_max else None
        # one workgroup per cluster, 2D beyond 65535 clusters
        self.sort_groups = (min(self.num_clusters, 65535), (self.num_clusters + 65534) // 65535)

    def bindings(self):
        suffix = self.kind.capitalize()  # decals/clustered.glsl, lights/clustered.glsl
        return {f"ClusterGrid{suffix}": self.grid, f"ClusterCounts{suffix}": self.counts,
                f"ClusterLists{suffix}": self.lists}

    def record_reset(self, cmd):
        cmd.fill(self.counts, 0)  # entries past a cluster's count are never read: lists need no reset

    def record_binning(self, cmd):
        cmd.bind(self.bin_pipeline, [self.frame.frame_group, self.group])
        cmd.dispatch((self.num_items + BIN_GROUP - 1) // BIN_GROUP)

    def record_sort(self, cmd):
        # the two variants sort disjoint clusters: no barrier between them
        cmd.bind(self.sort_small, [self.frame.frame_group, self.group])
        cmd.dispatch((self.num_clusters + SORT_GROUP - 1) // SORT_GROUP)
        if self.sort_large is not None:
            cmd.bind(self.sort_large, [self.frame.frame_group, self.group])
            cmd.dispatch(*self.sort_groups)

    def passes(self):
        return [("binning", self.record_binning), ("sort", self.record_sort)]

    def cluster_counts(self) -> np.ndarray:
        """(slices, tiles_y, tiles_x) uint32 per-cluster counts of the last frame (past capacity too)."""
        return self.counts.read(np.uint32).reshape(self.slices, self.tiles_y, self.tiles_x)

    def stats(self) -> dict[str, float]:
        return {**list_stats(self.cluster_counts(), self.capacity, "cluster"), "clusters": int(self.num_clusters)}


class _Clustered(StructureTechnique):
    name = "clustered"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": False}
    params = {"tile": Param(16, "screen tile edge of a cluster (pixels)", low=1, high=4096),
              "slices": Param(24, "depth slices of the froxel grid (exponential in view depth)", low=1, high=4096),
              "capacity": Param(64, "list entries per cluster; entries past it are dropped and counted",
                                low=1, high=1 << 20)}

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        return lists_refusal(cls.kind, params, device_info, scene)

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        self.structure = ClusteredGrid(self, self.kind, self.p["tile"], self.p["slices"], self.p["capacity"])


@register
class ClusteredDecals(_Clustered):
    kind = "decals"
    description = ("froxel grid (tile x exponential depth slices) of decal boxes binned with atomics each "
                   "frame, lists sorted by index; ordered blending exact")
    gather_shader = "decals/clustered.glsl"


@register
class ClusteredLights(_Clustered):
    kind = "lights"
    description = "froxel grid of light cut-off boxes binned with atomics each frame, lists sorted by index"
    gather_shader = "lights/clustered.glsl"
    falloffs = BOUNDED_FALLOFFS
