"""Shared by the bitmask techniques (implicit-grid, z-binning): word counts, the checks that
refuse what a device cannot hold, and the 64-bit counters their builds write. A bitmask has no
capacity to overflow: what can run out is buffer size and dispatch size, and those are refused
up front with the parameter to change."""
from __future__ import annotations

import numpy as np

from harness import gpu

from .base import TechniqueError

WORKGROUP = 64  # local_size_x of the build shaders: one invocation per item


def words_for(n_items: int) -> tuple[int, int]:
    """(fine words, coarse words) of one bitmask over n_items (at least one of each, so that
    buffers and loops stay well formed with no items)."""
    words = max(1, (n_items + 31) // 32)
    return words, max(1, (words + 31) // 32)


def check_buffer(ctx, owner: str, what: str, nbytes: int, hint: str):
    """TechniqueError when one storage buffer of nbytes exceeds the device's range."""
    limit = int(ctx.info.limits["max_storage_buffer_range"])
    if nbytes > limit:
        raise TechniqueError(f"{owner}: {what} need {nbytes} bytes, more than the device's storage buffer range "
                             f"({limit} bytes on {ctx.info.name}): {hint}")


def item_groups(ctx, owner: str, n_items: int) -> int:
    """Workgroups of a one-invocation-per-item dispatch; UnsupportedError past the device's limit."""
    groups = (n_items + WORKGROUP - 1) // WORKGROUP
    limit = int(ctx.info.limits["max_compute_work_group_count_x"])
    if groups > limit:
        raise gpu.UnsupportedError(f"{owner}: {n_items} items need {groups} workgroups of {WORKGROUP} in one "
                                   f"dispatch, more than maxComputeWorkGroupCount[0] = {limit} on {ctx.info.name}")
    return groups


def read_count64(buf, index: int = 0) -> int:
    """The (low, high) uint32 pair at `index` of a buffer as one integer."""
    lo, hi = buf.read(np.uint32, 2 * index + 2)[2 * index:2 * index + 2].astype(np.int64)
    return int(lo) | (int(hi) << 32)


def refuse_unordered(technique, other: str):
    """TechniqueError when a decal technique walks its bits in `other` order but the frame blends
    `ordered`: over-compositing in another order would be a different image, not an approximation
    the technique could report."""
    if technique.kind == "decals" and technique.p["order"] != "blend" and technique.frame.cfg.blend == "ordered":
        raise TechniqueError(f"decals/{technique.name}: order {other!r} walks decals in {other} order; blend mode "
                             "'ordered' needs order 'blend' (or use blend mode 'layered-wboit')")
