"""Moving scenes in the frame: the upload ring and the host's work per frame.

A renderer of a scene with motion (harness.scene.motion) keeps, besides its usual buffers, one
persistently mapped, host-visible upload ring of SLOTS slots, made once. Frame f's host work
(`prepare`): the scene at frame f (a closed form of f, numpy), its decals and lights packed as
the shaders read them (in frame 0's blend order), and what each technique derives on the host
(Technique.dynamic_arrays, e.g. ray-query's AABBs), written into slot f % SLOTS. The frame's
command buffer (one recorded per slot) starts with the upload pass, frame/upload: copies from
the slot into the device buffers, then the techniques' own passes update what they build from
them (clusters, grids, bitmasks are built every frame on the GPU anyway; acceleration structures
are rebuilt or refit). No allocation on the device after set-up; the host's time per frame is
reported beside the GPU's (host/update). With FrameConfig.motion = "gpu" the packed arrays are
moved by a compute pass instead (harness/render/gpu_motion.py), and the techniques that derive
arrays from them do so on the GPU too (ray-query's boxes: techniques/as_boxes.py).
"""
from __future__ import annotations

import numpy as np

from harness.scene.motion import scene_at

from techniques.base import TechniqueError
from .packing import pack_decals, pack_lights

SLOTS = 2
ALIGN = 256  # offsets of the regions in a slot (any copy alignment; a cache line or more)


def _aligned(n: int) -> int:
    return (n + ALIGN - 1) // ALIGN * ALIGN


class FrameUpdates:
    """The host's frame updates. host_bytes: what the last prepare() wrote into the ring."""

    def __init__(self, renderer):
        self.r = renderer
        first = self._arrays(scene_at(renderer.scene, 0), 0)
        self.regions, self.offsets, off = [], [], 0
        for buf, arr in first:
            self.regions.append((buf, arr.nbytes))
            self.offsets.append(off)
            off += _aligned(arr.nbytes)
        self.slot_bytes = max(off, ALIGN)
        self.ring = renderer.own(renderer.ctx.buffer(SLOTS * self.slot_bytes, host_visible=True))
        self.host_bytes = 0

    def _arrays(self, scene, frame: int) -> list:
        r = self.r
        decals, _ = pack_decals(scene, r.decal_order)
        lights = pack_lights(scene, r.cfg.tau)
        out = [(r.decals, decals), (r.lights, lights)]
        for t in r.techniques.values():
            out += t.dynamic_arrays(scene, decals, lights, frame)
        return out

    def record(self, cmd, slot: int, ts):
        """The upload pass of ring slot `slot` (frame/upload)."""
        base = slot * self.slot_bytes
        for (buf, nbytes), off in zip(self.regions, self.offsets):
            if nbytes:
                cmd.copy_buffer(self.ring, buf, nbytes, src_offset=base + off)
        cmd.barrier()
        cmd.timestamp(ts, "frame/upload")

    def prepare(self, frame: int) -> int:
        """The host's work for frame `frame`: its data into a ring slot; returns the slot."""
        slot = frame % SLOTS
        base = slot * self.slot_bytes
        arrays = self._arrays(scene_at(self.r.scene, frame), frame)
        if len(arrays) != len(self.regions):
            raise TechniqueError(f"frame {frame}: {len(arrays)} arrays to upload, {len(self.regions)} at set-up")
        ring = self.ring.bytes_
        self.host_bytes = 0
        for (buf, arr), (dst, nbytes), off in zip(arrays, self.regions, self.offsets):
            if buf is not dst or arr.nbytes != nbytes:
                raise TechniqueError(f"frame {frame}: an upload changed its buffer or size ({arr.nbytes} bytes, "
                                     f"{nbytes} at set-up): a technique's dynamic_arrays must keep both")
            ring[base + off:base + off + nbytes] = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
            self.host_bytes += nbytes
        return slot
