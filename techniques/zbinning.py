"""z-binning: screen tiles x depth bins of item bitmasks (Drobot, "Improved culling for tiled and
clustered rendering", SIGGRAPH 2017), for decals and for lights.

Screen tiles of `tile` pixels each hold a bitmask of the items whose projected screen rectangle
touches the tile; `bins` z-bins of equal view depth between the nearest and farthest visible item
each hold the items whose view-depth range overlaps the bin. A pixel's candidates are its tile's
mask AND its bin's mask, walked inside both rows' [first, last] non-zero word ranges, with a
coarse mask of non-zero words (as in the implicit grid) to skip empty ones. 2D + 1D instead of
a 3D froxel grid: memory is (tiles + bins) x (words + coarse words) uints, with no capacity and
nothing dropped; what does not fit the device's storage buffer range is refused with the
parameter to change.

Order, and why the bins hold masks: Drobot sorts the items by view depth, so that the items of a
bin are one contiguous index range and a bin needs only its [min, max]; the walk then visits
items in depth order. `ordered` blending needs (layer, weight, index) order instead. So by default
(param order = "blend") the bits are packed indices, which the packed decals have in blend order
(harness.render.frame), for tiles and bins alike, and each bin keeps a bitmask of its own beside
Drobot's [min, max] range (here over blend-order indices: the word range that bounds the walk).
Walking the set bits from low to high visits decals in blend order and lights in brute force's
summation order: `ordered` is exact without a per-pixel sort (bit-identical to brute force), and
the bins cull at least as tightly as depth-sorted ranges would (a range also holds every index
between min and max). The price is bins x words uints instead of 2 per bin, reported in stats().
With order = "depth" the bits are Drobot's: items sorted by the view depth of their centres
(once, on the host, with numpy; a buffer maps bit -> packed index), so a bin's bits are a few
contiguous words and its word range is narrow; the walk is then in depth order, so decals allow it
only with layered-wboit (`ordered` is refused) and light sums differ from brute force's by float
rounding. The bin masks stay (they cost little and make the walk exact per bin, where a range
alone would also hold the items in between that miss the bin).

Build (one pass, "build": frame/decals/build, frame/lights/build), every frame on the GPU
(shaders/zbinning_build.comp): fill the state with ~0 and the masks with 0; the depth range of
the visible items; one invocation turning it into the bins' start and bins per unit; the binning
with atomicOr (each item projects its 8 corners, like clustered's binning).

Screen space: the tiles exist only for the camera's pixels, so reflection hits get no decals or
lights from it (capabilities["reflections"] False), like clustered.
"""
from __future__ import annotations

import math

import numpy as np

from harness.constants import BOUNDED_FALLOFFS
from harness.layout import ZB_DIMS, ZB_STATE_HEADER, words

from . import register
from .base import Param, StructureTechnique, Technique
from .bitmask import (BitmaskStructure, item_centres, item_groups, order_param, order_refusal, read_count64,
                      size_refusal, sizes)

STATE_HEADER = words(ZB_STATE_HEADER)  # uints before the per-row word ranges


def tile_grid(width: int, height: int, tile: int) -> tuple[int, int]:
    """(tiles across, tiles down) of a width x height frame."""
    return (width + tile - 1) // tile, (height + tile - 1) // tile


class ZBins(BitmaskStructure):
    """The tile and z-bin bitmasks of one item kind, their buffers and the build pass."""

    def __init__(self, technique: Technique, kind: str, tile: int, bins: int, order: str):
        frame, ctx = technique.frame, technique.ctx
        self.frame, self.ctx, self.kind = frame, ctx, kind
        cam = frame.scene.camera
        self.n = len(frame.packed_decals) if kind == "decals" else len(frame.packed_lights)
        self.tile, self.bins = tile, bins
        self.tiles_x, self.tiles_y = tile_grid(frame.width, frame.height, tile)
        self.num_tiles = self.tiles_x * self.tiles_y
        self.words, self.coarse_words, self.mask_uints, self.state_uints = sizes(
            self.n, self.num_tiles + bins, STATE_HEADER)
        self.groups = item_groups(self.n)
        u = np.zeros(1, ZB_DIMS)
        u["grid"] = (self.tiles_x, self.tiles_y, tile, bins)
        u["sizes"] = (self.words, self.coarse_words, self.n, self.num_tiles)
        u["fwd_near"] = (*cam.view_rotation()[2], cam.near)
        u["far_"][:, 0] = cam.far
        self.dims = frame.own(ctx.uniform_buffer(u))
        self.state = frame.own(ctx.buffer(4 * self.state_uints, host_visible=False))
        self.masks = frame.own(ctx.buffer(4 * self.mask_uints, host_visible=False))
        self.counts = frame.own(ctx.buffer(16))  # binned (item, tile) and (item, bin) entries, 64-bit each
        bit_item = None
        if order == "depth" and self.n > 0:  # by ascending view depth of the centre (Drobot)
            bit_item = np.argsort(item_centres(frame, kind).astype(np.float64) @ cam.view_rotation()[2], kind="stable")
        self.finish(frame, ctx, technique.owner, kind, bit_item, "zbinning_build.comp", "Zb")

    def passes(self):
        return [("build", self.record_build)]

    def depth_range(self) -> tuple[float, float]:
        """(first bin's start, last bin's end) view depth of the last frame; start > end: nothing visible."""
        depth = self.state.read(np.uint32, STATE_HEADER).view(ZB_STATE_HEADER)[0]["depth"]
        return float(depth[0]), float(depth[1])

    def row_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """(tiles_y, tiles_x, words) tile masks and (bins, words) bin masks, uint32, of the last frame."""
        m = self.masks.read(np.uint32, (self.num_tiles + self.bins) * self.words).reshape(-1, self.words)
        return m[:self.num_tiles].reshape(self.tiles_y, self.tiles_x, self.words), m[self.num_tiles:]

    def stats(self) -> dict[str, float]:
        return {"tiles": self.num_tiles, "bins": self.bins, "words": self.words,
                "coarse_words": self.coarse_words, "mask_bytes": 4 * self.mask_uints,
                "mask_bytes_limit": int(self.ctx.info.limits["max_storage_buffer_range"]),
                "tile_entries": read_count64(self.counts, 0) if self.n else 0,
                "bin_entries": read_count64(self.counts, 1) if self.n else 0}


def _params(kind: str) -> dict[str, Param]:
    return {"tile": Param(16, "screen tile edge (pixels)", low=1, high=4096),
            "bins": Param(256, "z-bins of equal view depth between the nearest and farthest visible item",
                          low=1, high=1 << 16),
            "order": order_param(kind, "depth", "Drobot's sort by view depth: a bin's items are few contiguous words")}


class _ZBinning(StructureTechnique):
    name = "z-binning"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": False}  # screen tiles: a reflection hit has no pixel to look up
    params: dict[str, Param] = {}  # each kind's: _params(kind)

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        order = order_refusal(cls.kind, cls.name, params, config, "depth")
        if order or device_info is None or scene is None:
            return order
        n, tile, bins = scene.items(cls.kind), params["tile"], params["bins"]
        tiles = math.prod(tile_grid(scene.width, scene.height, tile))
        hint = "raise tile or lower bins" + (" or use fewer items" if n > 32 else "")
        return size_refusal(f"{cls.kind}/{cls.name}", device_info, n, tiles + bins, STATE_HEADER,
                            (f"{tiles} tiles + {bins} bins", f"{tiles + bins} rows"), hint)

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        self.structure = ZBins(self, self.kind, self.p["tile"], self.p["bins"], self.p["order"])


@register
class ZBinningDecals(_ZBinning):
    kind = "decals"
    description = ("screen-tile bitmasks AND view-depth bin bitmasks of the decals (Drobot 2017), binned each "
                   "frame; walked in blend order, ordered blending exact")
    gather_shader = "decals/zbinning.glsl"
    params = _params(kind)


@register
class ZBinningLights(_ZBinning):
    kind = "lights"
    description = "screen-tile bitmasks AND view-depth bin bitmasks of the light cut-off cubes (Drobot 2017)"
    gather_shader = "lights/zbinning.glsl"
    params = _params(kind)
    falloffs = BOUNDED_FALLOFFS
