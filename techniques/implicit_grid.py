"""implicit-grid: hierarchical bitmask implicit grids (Ikkala et al., "Hierarchical Bitmask
Implicit Grids", GRAPP 2024), for decals and for lights.

Per world axis a 1D grid of cells spans the union of the items' padded AABBs (camera-relative:
decal oriented boxes, light cut-off cubes). Each cell holds a bitmask with one bit per item whose
interval on that axis overlaps the cell; the items of a point are the AND of its three cells'
masks. A coarse bitmask per cell (one bit per 32-item word: is the word non-zero) lets the walk
skip empty words (param `hierarchy`: off, the walk ANDs every word, as the paper's rows "without
hierarchy"), and each cell's [first, last] non-zero word bounds it. The cells are cubes:
`resolution` of them on the longest axis, fewer on the others. (With `resolution` cells on every
axis, the floor scene's 3-unit-high y axis got 0.006-unit cells under 1.4-unit lights: each light
set 287 bits instead of 55, the build of 100k lights took 2.5x as long, and candidates per true
overlap only went from 1.11 to 1.10.) Memory is 3 x resolution x (words + coarse words) uints:
no capacity, nothing dropped; what does not fit the device's storage buffer range is refused with
the parameter to lower.

Order (param `order`): with "blend" (the default) bit i is packed item i, and the packed decals
already are in (layer, weight, index) blend order (harness.render.frame), so walking the set bits from
low to high visits decals in blend order and lights in brute force's summation order: `ordered`
blending is exact, without a per-pixel sort, and the image is bit-identical to brute force's.
Blend order is random in space, though, so a cell's bits spread over all words and a lookup ANDs
about n/32 words. With "morton" the bits follow the Z-order of the item centres (sorted once on the
host with numpy; a buffer maps bit -> packed index): neighbours share words and far fewer words
survive the coarse AND. The walk is then in Morton order, so decals allow it only with
layered-wboit (`ordered` is refused), and light sums differ from brute force's by float rounding.

Build (one pass, "build": frame/decals/build, frame/lights/build), every frame on the GPU
(shaders/implicit_grid_build.comp): fill the state with ~0 and the masks with 0; the bounds
reduction; one invocation turning it into the grid's origin and cells per unit; the binning with
atomicOr. Nothing is computed on the host per frame.

The grid lives in world space and holds every item, so it finds items at any point: reflection
hits get their decals and lights (capabilities["reflections"]).
"""
from __future__ import annotations

import numpy as np

from harness.constants import BOUNDED_FALLOFFS
from harness.gpu.accel import morton_order
from harness.layout import IG_DIMS, IG_STATE_HEADER, words

from . import register
from .base import Param, StructureTechnique, Technique
from .bitmask import (BitmaskStructure, item_centres, item_groups, order_param, order_refusal, read_count64,
                      size_refusal, sizes)

STATE_HEADER = words(IG_STATE_HEADER)  # uints before the per-row word ranges


class ImplicitGrid(BitmaskStructure):
    """The three 1D bitmask grids of one item kind, their buffers and the build pass."""

    def __init__(self, technique: Technique, kind: str, resolution: int, order: str, hierarchy: bool = True):
        frame, ctx = technique.frame, technique.ctx
        self.frame, self.ctx, self.kind = frame, ctx, kind
        self.n = len(frame.packed_decals) if kind == "decals" else len(frame.packed_lights)
        self.res = resolution
        self.words, self.coarse_words, self.mask_uints, self.state_uints = sizes(self.n, 3 * resolution, STATE_HEADER,
                                                                                 hierarchy)
        self.groups = item_groups(self.n)
        dims = np.zeros(1, IG_DIMS)
        dims["dims"] = (resolution, self.words, self.coarse_words, self.n)
        self.dims = frame.own(ctx.uniform_buffer(dims))
        self.state = frame.own(ctx.buffer(4 * self.state_uints, host_visible=False))
        self.masks = frame.own(ctx.buffer(4 * self.mask_uints, host_visible=False))
        self.counts = frame.own(ctx.buffer(8))  # binned (item, axis, cell) entries, 64-bit
        bit_item = None
        if order == "morton" and self.n > 0:  # neighbours in space share words
            bit_item = morton_order(item_centres(frame, kind).astype(np.float64))
        self.finish(frame, ctx, technique.owner, kind, bit_item, "implicit_grid_build.comp", "Ig", hierarchy)

    def passes(self):
        return [("build", self.record_build)]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's (low, high) corners of the last frame, camera-relative float32."""
        s = self.state.read(np.uint32, STATE_HEADER).view(IG_STATE_HEADER)[0]
        return s["origin"][:3].copy(), s["top"][:3].copy()

    def row_masks(self) -> np.ndarray:
        """(3, resolution, words) uint32 fine masks of the last frame; bit b is item bit_item[b]."""
        m = self.masks.read(np.uint32, 3 * self.res * self.words)
        return m.reshape(3, self.res, self.words)

    def stats(self) -> dict[str, float]:
        return {"resolution": self.res, "cells": 3 * self.res, "words": self.words,
                "coarse_words": self.coarse_words, "hierarchy": int(self.hierarchy), "mask_bytes": 4 * self.mask_uints,
                "mask_bytes_limit": int(self.ctx.info.limits["max_storage_buffer_range"]),
                "binned_entries": read_count64(self.counts) if self.n else 0}


def _params(kind: str) -> dict[str, Param]:
    return {"resolution": Param(512, "cells on the grid's longest axis (cubic cells; the paper's default 512)",
                                low=1, high=1 << 16),
            "order": order_param(kind, "morton", "Z-order of the item centres: fewer words per lookup"),
            "hierarchy": Param(True, "the coarse level (a bit per non-zero 32-item word) that lets a lookup skip "
                                     "empty words; false: every word of the cells' common range is ANDed "
                                     "(the paper's rows without hierarchy; the same image)")}


class _ImplicitGrid(StructureTechnique):
    name = "implicit-grid"
    shading_paths = ("deferred", "forward", "visibility-buffer")
    capabilities = {"reflections": True}  # world-space cells hold every item: any point can look up
    params: dict[str, Param] = {}  # each kind's: _params(kind)

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        order = order_refusal(cls.kind, cls.name, params, config, "morton")
        if order or device_info is None or scene is None:
            return order
        n, rows = scene.items(cls.kind), 3 * params["resolution"]
        hint = "lower resolution (cells on the longest axis)" + (" or use fewer items" if n > 32 else "")
        return size_refusal(f"{cls.kind}/{cls.name}", device_info, n, rows, STATE_HEADER,
                            (f"{rows} cells", f"{rows} cells"), hint, params["hierarchy"])

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        self.structure = ImplicitGrid(self, self.kind, self.p["resolution"], self.p["order"], self.p["hierarchy"])


@register
class ImplicitGridDecals(_ImplicitGrid):
    kind = "decals"
    description = ("per-axis 1D bitmask grids over the decals' world AABBs, ANDed at each point, coarse word "
                   "masks skip empty words (Ikkala et al. 2024); walked in blend order, ordered blending exact")
    gather_shader = "decals/implicit_grid.glsl"
    params = _params(kind)


@register
class ImplicitGridLights(_ImplicitGrid):
    kind = "lights"
    description = ("per-axis 1D bitmask grids over the lights' cut-off cubes, ANDed at each point "
                   "(Ikkala et al. 2024); walked in index order")
    gather_shader = "lights/implicit_grid.glsl"
    params = _params(kind)
    falloffs = BOUNDED_FALLOFFS
