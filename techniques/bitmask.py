"""Shared by the bitmask techniques (implicit-grid, z-binning): word counts, the checks that
refuse what a device cannot hold, and the 64-bit counters their builds write. A bitmask has no
capacity to overflow: what can run out is buffer size and dispatch size, and those are refused
by the techniques' pre-flight check (Technique.refuses), with the parameter to change."""
from __future__ import annotations

import numpy as np

from harness import gpu
from harness.layout import ITEM_KINDS

from .base import Param, Refusal, own_set, setting

WORKGROUP = 64  # local_size_x of the build shaders: one invocation per item


def words_for(n_items: int) -> tuple[int, int]:
    """(fine words, coarse words) of one bitmask over n_items (at least one of each, so that
    buffers and loops stay well formed with no items)."""
    words = max(1, (n_items + 31) // 32)
    return words, max(1, (words + 31) // 32)


def sizes(n_items: int, rows: int, state_header: int, hierarchy: bool = True) -> tuple[int, int, int, int]:
    """(fine words, coarse words, mask uints, state uints) of `rows` bitmasks over n_items, with
    a state of `state_header` uints and a word range per row; no coarse words without hierarchy."""
    words, coarse = words_for(n_items)
    coarse = coarse if hierarchy else 0
    return words, coarse, rows * (words + coarse), state_header + 2 * rows


def item_groups(n_items: int) -> int:
    """Workgroups of a one-invocation-per-item dispatch."""
    return (n_items + WORKGROUP - 1) // WORKGROUP


def size_refusal(owner: str, device_info, n_items: int, rows: int, state_header: int, texts: tuple[str, str],
                 hint: str, hierarchy: bool = True) -> Refusal | None:
    """Why the bitmasks of `rows` rows over n_items fit no storage buffer or dispatch of the
    device, or None. texts: how the message names the rows of the masks and of the word ranges."""
    words, coarse, mask_uints, state_uints = sizes(n_items, rows, state_header, hierarchy)
    limit = int(device_info.limits["max_storage_buffer_range"])
    for what, nbytes in ((f"the bitmasks of {texts[0]} x {words} + {coarse} words", 4 * mask_uints),
                         (f"the word ranges of {texts[1]}", 4 * state_uints)):
        if nbytes > limit:
            return Refusal(f"{owner}: {what} need {nbytes} bytes, more than the device's storage buffer range "
                           f"({limit} bytes on {device_info.name}): {hint}")
    groups, most = item_groups(n_items), int(device_info.limits["max_compute_work_group_count_x"])
    if groups > most:
        return Refusal.of_device(f"{owner}: {n_items} items need {groups} workgroups of {WORKGROUP} in one "
                                 f"dispatch, more than maxComputeWorkGroupCount[0] = {most} on {device_info.name}")
    return None


def read_count64(buf, index: int = 0) -> int:
    """The (low, high) uint32 pair at `index` of a buffer as one integer."""
    lo, hi = buf.read(np.uint32, 2 * index + 2)[2 * index:2 * index + 2].astype(np.int64)
    return int(lo) | (int(hi) << 32)


def order_refusal(kind: str, name: str, params: dict, config, other: str) -> Refusal | None:
    """Why a decal technique that walks its bits in `other` order cannot blend this frame, or
    None: over-compositing in another order than `ordered` asks would be a different image, not
    an approximation the technique could report."""
    if kind == "decals" and params["order"] != "blend" and setting(config, "blend") == "ordered":
        return Refusal(f"decals/{name}: order {other!r} walks decals in {other} order; blend mode "
                       "'ordered' needs order 'blend' (or use blend mode 'layered-wboit')")
    return None


def order_param(kind: str, other: str, gain: str) -> Param:
    """The `order` parameter of a bitmask technique of `kind`, told in that kind's terms: a decal's
    bit order is its blend order, a light's only the order of a sum (any falloff takes either)."""
    if kind == "decals":
        text = (f"bit order: blend (packed index: exact ordered blending, brute force's summation order) or "
                f"{other} ({gain}; with layered-wboit only)")
    else:
        text = (f"bit order: blend (index order: brute force's summation order) or {other} ({gain}; the same "
                "lights summed in another order, so a pixel may differ from brute force in its last bits)")
    return Param("blend", text, choices=("blend", other))


def item_centres(frame, kind: str) -> np.ndarray:
    """(n, 3) float32 camera-relative centres of the packed items of `kind`."""
    if kind == "decals":
        return frame.packed_decals["center"][:, :3]
    return frame.packed_lights["pos_radius"][:, :3]


BUILD_STAGES = ("bounds", "finalize", "bin")


class BitmaskStructure:
    """What the bitmask techniques share once their buffers (dims, state, masks, counts) are
    made: the bit order map, the descriptor set, the three build pipelines and the build pass."""

    def finish(self, frame, ctx, owner: str, kind: str, bit_item: np.ndarray | None, build_shader: str,
               prefix: str, hierarchy: bool = True):
        """bit_item: bit b holds packed item bit_item[b] (None: bit b = item b, blend order);
        prefix: of the build shader's block names (IgState...); hierarchy False: the build writes
        no coarse masks and the gather walks word by word."""
        self.hierarchy = hierarchy
        self.mapped = bit_item is not None and self.n > 0
        if self.mapped:
            self.bit_item = bit_item.astype(np.uint32)
            self.map = frame.own(ctx.array_buffer(self.bit_item))
        else:
            self.bit_item = np.arange(self.n, dtype=np.uint32)
            self.map = frame.own(ctx.buffer(16))
        flat = {} if hierarchy else {"HIERARCHY": 0}  # only when off: the usual shaders keep their defines
        spvs = [gpu.compile_file(build_shader, {"ITEM_KIND": ITEM_KINDS[kind], "STAGE": s,
                                                "ITEM_MAPPED": int(self.mapped), **flat})
                for s in range(len(BUILD_STAGES))]
        self.layout, self.group = own_set(frame, owner, {f"{build_shader} stage {s}": spv for s, spv in zip(
            BUILD_STAGES, spvs)}, 1, {f"{prefix}DimsBlock": self.dims, f"{prefix}State": self.state,
                                      f"{prefix}Masks": self.masks, f"{prefix}Stats": self.counts,
                                      f"{prefix}Map": self.map})
        layouts = [frame.frame_layout, self.layout]
        self.pipelines = [frame.own(gpu.ComputePipeline(ctx, spv, layouts)) for spv in spvs]

    def gather_defines(self) -> dict:
        """The shading pass's defines of this kind's gather (shaders/bitmask_set.glsl)."""
        prefix = "DECAL" if self.kind == "decals" else "LIGHT"
        return {f"{prefix}_BITS_MAPPED": int(self.mapped), **({} if self.hierarchy else {f"{prefix}_BITS_FLAT": 1})}

    def bindings(self):
        # shaders/bitmask_set.glsl's BM(name): the kind's own names; the map only where bits are mapped
        bm = f"bm_{self.kind[:-1]}_"
        out = {f"{bm}Dims": self.dims, f"{bm}State": self.state, f"{bm}Masks": self.masks}
        return {**out, f"{bm}Map": self.map} if self.mapped else out

    def record_build(self, cmd):
        if self.n == 0:
            return  # the gathers return before reading anything
        # The clears belong to the build: their cost grows with the items and the grid.
        cmd.fill(self.state, 0xFFFFFFFF)
        cmd.fill(self.masks, 0)
        cmd.fill(self.counts, 0)
        for pipeline, x in zip(self.pipelines, [self.groups, 1, self.groups]):
            cmd.barrier()
            cmd.bind(pipeline, [self.frame.frame_group, self.group])
            cmd.dispatch(x)
