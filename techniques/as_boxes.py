"""What the acceleration-structure techniques (ray-query, ray-tracing-pipeline) build from: each
item's padded AABB (layout "aabb") or its TLAS instance transform (layout "instances"), and the
Morton code that orders them for lavapipe's builder, which keeps input order.

Each is one formula, written twice: in numpy float32 here (the host path, and every static
frame) and in GLSL in shaders/include/as_boxes.glsl (the GPU path), operation for operation.
Both sides do only correctly rounded float32 adds, subtracts and multiplies (GLSL `precise`: no
fused multiply-add), abs, min/max and multiplies by powers of two, so the GPU's boxes, codes and
hence its sort order are the host's bit for bit: the motion = "gpu" path builds the structures
the host path builds. The boxes start from the packed float32 records the shaders test, so the
padding only has to cover float32 rounding (the pads are the technique's: ray_query.PADS).

GpuBoxes: the GPU passes (shaders/as_boxes.comp) that derive a frame's build input from the
packed decal or light array in place of the host, when the motion pass (harness/render/
gpu_motion.py) moves the items: on a rebuild frame the Morton codes and their radix sort
(techniques/gpu_sort.py), then the records in that order; on a refit frame the records in the
order of the last build.
"""
from __future__ import annotations

import numpy as np

from harness import gpu
from harness.layout import AS_BOX_PARAMS, DECAL_AXES, ITEM_KINDS

from .base import own_set
from .gpu_sort import GpuRadixSort

SHADER = "as_boxes.comp"
GROUP = 64  # local_size_x of shaders/as_boxes.comp
MORTON_BITS = 30  # 10 a coordinate
STAGES = ("bounds", "codes", "records")
LAYOUT_IDS = {"aabb": 0, "instances": 1}
INSTANCE_MASK = 0xFF
_F = np.float32


def padded_boxes(lo: np.ndarray, hi: np.ndarray, pads) -> np.ndarray:
    """(N, 6) float32 boxes (min xyz, max xyz) from float32 bounds, padded outward by
    pads = (relative to the size, relative to the distance from the camera, floor)."""
    rel, dist, floor = (_F(p) for p in pads)
    size = hi - lo
    mag = np.maximum(np.abs(lo), np.abs(hi))
    pad = (rel * size + dist * mag) + floor
    return np.concatenate([lo - pad, hi + pad], axis=1)


def decal_boxes(packed: np.ndarray, pads, scale: float = 1.0) -> np.ndarray:
    """The padded camera-relative AABBs of packed decals (layout.DECAL records): centre +- |R| half
    extents, the half sizes times `scale`."""
    x, y, z = (packed[a] for a in DECAL_AXES)
    e = (np.abs(x[:, :3]) * x[:, 3:4] + np.abs(y[:, :3]) * y[:, 3:4]) + np.abs(z[:, :3]) * z[:, 3:4]
    e = e * _F(scale)
    c = packed["center"][:, :3]
    return padded_boxes(c - e, c + e, pads)


def light_boxes(packed: np.ndarray, pads) -> np.ndarray:
    """The padded cubes of half size r (the cut-off radius) of packed lights (layout.LIGHT)."""
    c, r = packed["pos_radius"][:, :3], packed["pos_radius"][:, 3:4]
    return padded_boxes(c - r, c + r, pads)


def box_centres(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, :3] + boxes[:, 3:]) * _F(0.5)


def _spread_bits(v: np.ndarray) -> np.ndarray:
    v = v & np.uint32(0x3FF)
    for shift, mask in ((16, 0x030000FF), (8, 0x0300F00F), (4, 0x030C30C3), (2, 0x09249249)):
        v = (v | (v << np.uint32(shift))) & np.uint32(mask)
    return v


def morton_codes32(centres: np.ndarray) -> np.ndarray:
    """(N,) uint32 30-bit Morton codes of float32 points over their own bounds, 2^k cells per unit
    with k the largest that keeps the extent under 1024 cells (a power of two: exact everywhere,
    where 1023 / extent would need a correctly rounded division on the GPU)."""
    c = np.asarray(centres, _F).reshape(-1, 3)
    if not len(c):
        return np.zeros(0, np.uint32)
    lo = c.min(0)
    _, e = np.frexp(c.max(0) - lo)
    cells = np.ldexp(_F(1.0), np.clip(10 - e, -126, 127)).astype(_F)
    q = np.minimum(((c - lo) * cells).astype(np.uint32), np.uint32(1023))
    return (_spread_bits(q[:, 0]) << np.uint32(2)) | (_spread_bits(q[:, 1]) << np.uint32(1)) | _spread_bits(q[:, 2])


def morton_order(centres: np.ndarray) -> np.ndarray:
    """The stable argsort of morton_codes32 (the GPU's radix sort of the same codes gives it too)."""
    return np.argsort(morton_codes32(centres), kind="stable")


def decal_transforms(packed: np.ndarray) -> np.ndarray:
    """(N, 3, 4) float32 unit box -> decal box transforms of packed decals: axes times half extents
    in the first three columns, the camera-relative centre in the last."""
    m = np.empty((len(packed), 3, 4), _F)
    for k, a in enumerate(DECAL_AXES):
        m[:, :, k] = packed[a][:, :3] * packed[a][:, 3:4]
    m[:, :, 3] = packed["center"][:, :3]
    return m


class GpuBoxes:
    """The build input of one acceleration structure derived on the GPU from the packed array of
    `kind` (read through the frame's set 0), `count` items.
      records: the buffer the build reads (a BLAS's AABBs or a TLAS's instances), written in place;
      order:   record -> packed item (the ray-query map, or the instances' own order buffer): kept
               from the last build on refit frames, rewritten by every sort;
      sorts:   whether any frame is a rebuild (else no codes, no sort);
      scale:   decals: the half-size scale of the boxes; blas_address: instances: the unit box's;
      owner:   the technique it serves, named by a binding error.
    Everything is made once; the passes record the same commands every frame."""

    def __init__(self, frame, owner: str, kind: str, layout: str, records, order, count: int, pads, sorts: bool,
                 scale: float = 1.0, blas_address: int = 0):
        ctx, own = frame.ctx, frame.own
        self.frame, self.order, self.count = frame, order, int(count)
        self.groups = (self.count + GROUP - 1) // GROUP
        self.sorter = own(GpuRadixSort(ctx, self.count, key_bits=MORTON_BITS)) if sorts else None
        self.bounds = own(ctx.buffer(6 * 4, host_visible=False))
        keys = self.sorter.keys if sorts else own(ctx.buffer(16, host_visible=False))
        defs = {"ITEM_KIND": ITEM_KINDS[kind], "LAYOUT": LAYOUT_IDS[layout]}
        stages = range(len(STAGES)) if sorts else (STAGES.index("records"),)
        spvs = {STAGES[s]: gpu.compile_file(SHADER, {**defs, "STAGE": s}) for s in stages}
        self.set_layout, self.group = own_set(frame, owner, {f"{SHADER} stage {s}": spv for s, spv in spvs.items()}, 1,
                                              {"AsBounds": self.bounds, "AsKeys": keys, "AsOrder": order,
                                               "AsRecords": records})
        self.pipelines = {s: own(gpu.ComputePipeline(ctx, spv, [frame.frame_layout, self.set_layout],
                                                     push_bytes=AS_BOX_PARAMS.itemsize)) for s, spv in spvs.items()}
        self.params = np.zeros(1, AS_BOX_PARAMS)
        self.params["pads"] = (*pads, scale)
        self.params["params"] = (self.count, blas_address & 0xFFFFFFFF, blas_address >> 32, 0)

    def _dispatch(self, cmd, stage: str):
        pipeline = self.pipelines[stage]
        cmd.bind(pipeline, [self.frame.frame_group, self.group])
        cmd.push(pipeline, self.params)
        cmd.dispatch(self.groups)

    def record_sort(self, cmd):
        """A rebuild's order: the Morton codes of this frame's items, sorted; the permutation into
        `order` (barriers included)."""
        cmd.fill(self.bounds, 0xFFFFFFFF)
        cmd.barrier()
        self._dispatch(cmd, "bounds")
        cmd.barrier()
        self._dispatch(cmd, "codes")
        self.sorter.record(cmd)  # barriers before and after
        cmd.copy_buffer(self.sorter.values, self.order, self.count * 4)  # barriers around it

    def record_records(self, cmd):
        """The build input: record j from item order[j]."""
        self._dispatch(cmd, "records")
