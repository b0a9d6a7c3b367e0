"""tiled-2.5d: tiled culling with per-tile depth bounds and a 2.5D depth mask (Harada, McKee and
Yang, "Forward+: Bringing deferred lighting to the next level", Eurographics 2012; Harada, "A 2.5D
culling for Forward+", SIGGRAPH Asia 2012 technical briefs), for decals and for lights.

One compute pass ("cull": frame/decals/cull, frame/lights/cull), every frame on the GPU
(shaders/tiled_cull.comp), one workgroup per screen tile of `tile` pixels:
  - the tile's view-depth range from the depths of its geometry pixels, and a 32-slice bitmask of
    the depths they occupy (the 2.5D mask: a tile that spans a foreground edge and a far wall
    keeps only the slices with surfaces, not the empty depths between);
  - every item (decal: its oriented box; light: its cut-off cube of half-size r under the paper
    falloff, its sphere under the windowed one) against the tile's four side planes, its depth
    range and the mask, by the item's extent along each plane's normal and the view axis (exact
    for a box against a plane, tighter than a bounding sphere), padded, so the test is conservative;
  - the survivors, ranked in chunks of 256 items by a prefix count over a shared-memory bitmask,
    go to a shared list and then to the tile's global list of `capacity` entries, in ascending
    packed index: `ordered` blending is exact with no sort. A tile's count keeps counting past
    capacity: the entries past it are dropped and counted (stats: dropped, overflow_tiles), so an
    overflowing frame shows as an image that differs, never as a silent cap.
The gather walks the pixel's tile list with the exact test (decal_eval, light_inside).

Where the depths come from, by shading path: deferred reads the G-buffer positions, the very
points its shading pass shades. Forward (Forward+ proper: the depth pre-pass) and the visibility
buffer have no position image; the cull reads the frame's depth buffer instead (FrameInputs.depth,
written by the pre-pass or the visibility pass before the frame's barrier, in GENERAL layout,
sampled with texelFetch as deferred-decals does). There a geometry pixel of depth d counts as the
view-depth interval [d - slack, d + slack] maps to (reconstructed at the pixel centre with
frame.inv_view_proj): the point the shading pass shades (the forward fragment's interpolated
position, the visibility buffer's ray-plane intersection) lies at the stored depth only up to
rounding and the format's step, so the bounds and the mask stay conservative; d16 and d24s8 only
loosen them. Screen tiles have no lookup at a reflection hit
(capabilities["reflections"] False), as z-binning and clustered. Built from the packed items on
the GPU every frame, a moving scene costs nothing more than a static one.
"""
from __future__ import annotations

import math

import numpy as np

from harness import gpu
from harness.constants import BOUNDED_FALLOFFS
from harness.layout import ITEM_KINDS, TILED_GRID

from . import register
from .base import Param, Refusal, SceneSize, StructureTechnique, Technique, list_stats, own_set

# One step of each depth format, in normalised depth (d32: float, no fixed step).
DEPTH_STEPS = {"d32": 0.0, "d24s8": 1.0 / (2 ** 24 - 1), "d16": 1.0 / (2 ** 16 - 1)}
# How far a stored depth may lie from the shaded point's: the unorm conversion rounds (or
# truncates) by at most one step; the vertex transform and the interpolation round by about a
# float32 ulp of 1.0 each, given 8 ulps. Measured on the test scenes at d32 (floor, arena, zdm2):
# no true overlap is missed even with no slack, and these 8 ulps add 0-0.7% candidates.
DEPTH_FLOAT_SLACK = 8 * 2.0 ** -23


def tile_grid(width: int, height: int, tile: int) -> tuple[int, int]:
    """(tiles across, tiles down) of a width x height frame."""
    return (width + tile - 1) // tile, (height + tile - 1) // tile


def lists_refusal(kind: str, params: dict, device_info, scene: SceneSize | None) -> Refusal | None:
    """Why the tile lists of this frame fit no storage buffer of the device, or None."""
    if device_info is None or scene is None:
        return None
    tiles = math.prod(tile_grid(scene.width, scene.height, params["tile"]))
    capacity, limit = params["capacity"], int(device_info.limits["max_storage_buffer_range"])
    if tiles * capacity * 4 <= limit:
        return None
    return Refusal(f"{kind}/tiled-2.5d: {tiles} tiles x capacity {capacity} x 4 bytes exceeds the device's "
                   f"storage buffer range ({limit} bytes): lower capacity or raise tile")


class TileLists:
    """The per-tile lists of one item kind, their buffers and the cull pass."""

    def __init__(self, technique: Technique, kind: str, tile: int, capacity: int):
        frame, ctx = technique.frame, technique.ctx
        self.frame, self.ctx, self.kind = frame, ctx, kind
        self.tile, self.capacity = tile, capacity
        self.tiles_x, self.tiles_y = tile_grid(frame.width, frame.height, tile)
        self.num_tiles = self.tiles_x * self.tiles_y
        u = np.zeros(1, TILED_GRID)
        u["fwd"] = (*frame.scene.camera.view_rotation()[2], float(frame.cfg.falloff == "paper"))
        u["dims"] = (self.tiles_x, self.tiles_y, tile, capacity)
        self.grid = frame.own(ctx.uniform_buffer(u))
        # every tile's workgroup writes its count each frame: nothing to reset
        self.counts = frame.own(ctx.buffer(self.num_tiles * 4, host_visible=False))
        self.lists = frame.own(ctx.buffer(self.num_tiles * capacity * 4, host_visible=False))
        resources = {"TiledGridBlock": self.grid, "TileCounts": self.counts, "TileLists": self.lists}
        defines = {"ITEM_KIND": ITEM_KINDS[kind]}
        if frame.cfg.shading != "deferred":  # no G-buffer positions: the cull reads the depth buffer
            self.depth_sampler = frame.own(ctx.sampler(linear=False))
            resources["depth_tex"] = (frame.depth, self.depth_sampler)
            slack = DEPTH_STEPS[frame.cfg.depth_format] + DEPTH_FLOAT_SLACK
            defines.update(DEPTH_SOURCE=1, DEPTH_SLACK=f"float({slack!r})")
        spv = gpu.compile_file("tiled_cull.comp", defines)
        self.layout, self.group = own_set(frame, technique.owner, {"tiled_cull.comp": spv}, 1, resources)
        self.pipeline = frame.own(gpu.ComputePipeline(ctx, spv, [frame.frame_layout, self.layout]))

    def bindings(self):
        suffix = self.kind.capitalize()  # decals/tiled.glsl, lights/tiled.glsl
        return {f"TiledGrid{suffix}": self.grid, f"TileCounts{suffix}": self.counts,
                f"TileLists{suffix}": self.lists}

    def record_cull(self, cmd):
        cmd.bind(self.pipeline, [self.frame.frame_group, self.group])
        cmd.dispatch(self.tiles_x, self.tiles_y)

    def passes(self):
        return [("cull", self.record_cull)]

    def tile_counts(self) -> np.ndarray:
        """(tiles_y, tiles_x) uint32 per-tile counts of the last frame (past capacity too)."""
        return self.counts.read(np.uint32).reshape(self.tiles_y, self.tiles_x)

    def tile_lists(self) -> np.ndarray:
        """(tiles_y, tiles_x, capacity) uint32 stored entries of the last frame (valid up to the count)."""
        return self.lists.read(np.uint32).reshape(self.tiles_y, self.tiles_x, self.capacity)

    def stats(self) -> dict[str, float]:
        return {**list_stats(self.tile_counts(), self.capacity, "tile"), "tiles": int(self.num_tiles),
                "list_bytes": int(self.num_tiles * (self.capacity + 1) * 4)}


class _Tiled(StructureTechnique):
    name = "tiled-2.5d"
    shading_paths = ("deferred", "forward", "visibility-buffer")  # depths: G-buffer positions or the depth buffer
    capabilities = {"reflections": False}  # screen tiles: a reflection hit has no tile to look up
    # capacity: 10k lights on the floor scene at 1920x1017 put 540 in the fullest tile; 1024 costs
    # 30 MiB of lists there
    params = {"tile": Param(16, "screen tile edge (pixels); one workgroup per tile", low=1, high=256),
              "capacity": Param(1024, "list entries per tile; entries past it are dropped and counted",
                                low=1, high=1 << 20)}

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        return lists_refusal(cls.kind, params, device_info, scene)

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        self.structure = TileLists(self, self.kind, self.p["tile"], self.p["capacity"])


@register
class TiledDecals(_Tiled):
    kind = "decals"
    description = ("screen tiles with depth bounds and a 32-slice 2.5D depth mask, decal boxes "
                   "culled per tile each frame (Harada 2012); lists in index order, ordered exact")
    gather_shader = "decals/tiled.glsl"


@register
class TiledLights(_Tiled):
    kind = "lights"
    description = ("screen tiles with depth bounds and a 32-slice 2.5D depth mask, light cut-off "
                   "volumes culled per tile each frame (Harada 2012 Forward+)")
    gather_shader = "lights/tiled.glsl"
    falloffs = BOUNDED_FALLOFFS
