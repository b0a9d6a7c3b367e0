"""Moving scenes with the motion on the GPU (FrameConfig.motion = "gpu"): one compute pass,
frame/motion, evaluates harness/scene/motion.py's closed form for every moving decal and light
and writes their records of the packed arrays in place (shaders/motion.comp). The host's work
per frame is one 16-byte record (the frame's rotation angles); the techniques that build their
structures on the GPU every frame (clustered, implicit-grid, z-binning, brute force, deferred
decals, light volumes) then read the moved arrays with no other host step.

Precision. The host path subtracts the camera in float64 (packing.py) from a float64 centre plus
a float32 offset. Here each moving item carries its frame-0 camera-relative position as float64
split into a float32 high part and the float32 rest (hi + lo), and the pass adds the float32
offset with a two-sum, so the result is the float64 sum rounded once to float32, as on the host
(a float32 base alone would round twice and differ in the last bit, far from the origin by
more). The offset's sin and cos come from per-item cos/sin of the phase and the frame's
cos(w) - 1 and sin(w) (computed on the host in float64): one or two float32 roundings away from
the host's float64 values, well under the 1e-5 the tests allow.

The acceleration-structure techniques (ray-query, ray-tracing-pipeline) derive their build
input from the moved arrays on the GPU too (techniques/as_boxes.py: pass "boxes", and "sort" on
rebuild frames), so with the usual techniques the host writes the one record and nothing per item
(`host_bytes`). What only the host does is refused, not done on the host behind the pass's back:
* re-placement from the pool (spawn_per_frame > 0): motion = "host" does it;
* a technique that derives arrays on the host every frame (Technique.dynamic_arrays not empty
  with motion = "gpu"; none of the built-in techniques does).
"""
from __future__ import annotations

import math

import numpy as np

from harness import gpu
from harness.scene.motion import LIGHT_HALF_SIZE, SPIN_TURNS, TURN_FRAMES, scene_at

from techniques.base import TechniqueError
from harness.constants import PAPER_TAU
from .dynamic import SLOTS
from harness.layout import MOTION_FRAME, MOTION_ITEM, MOTION_PARAMS

SHADER = "motion.comp"
GROUP = 64  # local_size_x of shaders/motion.comp


def motion_frame(frame: int) -> np.ndarray:
    """The per-frame record: the circle's angle step and the decals' spin at `frame`."""
    w = 2 * np.pi * frame / TURN_FRAMES
    spin = 2 * np.pi * SPIN_TURNS * frame / TURN_FRAMES
    rec = np.zeros(1, MOTION_FRAME)
    # cos(w) - 1 as -2 sin^2(w/2): exact near w = 0, where the subtraction would cancel
    rec["circle"] = (-2.0 * math.sin(w / 2) ** 2, math.sin(w), math.cos(spin), math.sin(spin))
    return rec


def _split(base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hi = base.astype(np.float32)
    return hi, (base - hi).astype(np.float32)


def decal_items(scene, order: np.ndarray) -> np.ndarray:
    """MOTION_ITEM records of the moving decals, in packed order (slot = packed index)."""
    m = scene.motion
    slots = np.nonzero(m.decal_moves[order])[0]
    src = order[slots]
    d = m.decals
    out = np.zeros(len(slots), MOTION_ITEM)
    hi, lo = _split(d.center[src] - scene.camera.position)
    half = d.half_extents[src]
    out["base_hi"][:, :3], out["base_lo"][:, :3] = hi, lo
    out["base_hi"][:, 3] = (m.travel * 0.5) * (half[:, 0] + half[:, 1])  # float32, as the host's
    out["base_lo"][:, 3] = np.cos(m.decal_phase[src])
    out["x"][:, :3], out["x"][:, 3] = d.rotation[src][:, :, 0], np.sin(m.decal_phase[src])
    out["y"][:, :3] = d.rotation[src][:, :, 1]
    out["y"][:, 3] = slots.astype(np.uint32).view(np.float32)
    return out


def light_items(scene) -> np.ndarray:
    """MOTION_ITEM records of the moving lights: circles in world x, z."""
    m = scene.motion
    slots = np.nonzero(m.light_moves)[0]
    li = m.lights
    out = np.zeros(len(slots), MOTION_ITEM)
    hi, lo = _split(li.position[slots] - scene.camera.position)
    out["base_hi"][:, :3], out["base_lo"][:, :3] = hi, lo
    out["base_hi"][:, 3] = m.travel * LIGHT_HALF_SIZE * li.subset(m.light_moves).radius(PAPER_TAU).astype(np.float64)
    out["base_lo"][:, 3] = np.cos(m.light_phase[slots])
    out["x"][:, :3], out["x"][:, 3] = (1, 0, 0), np.sin(m.light_phase[slots])
    out["y"][:, :3] = (0, 0, 1)
    out["y"][:, 3] = slots.astype(np.uint32).view(np.float32)
    return out


class GpuMotion:
    """The renderer's frame updates (the interface of dynamic.FrameUpdates: prepare, record)
    with the motion on the GPU. Everything is made once; a frame writes one record.
    host_bytes: what the last prepare() wrote for the GPU (the record)."""

    def __init__(self, renderer):
        r = self.r = renderer
        scene, ctx = r.scene, r.ctx
        m = scene.motion
        if m.spawn_per_frame:
            raise TechniqueError(f"motion = 'gpu': re-placing decals from the pool (spawn_per_frame = "
                                 f"{m.spawn_per_frame}) runs only on the host; use motion = 'host', or "
                                 "spawn_per_frame = 0")
        first = scene_at(scene, 0)
        for t in r.techniques.values():
            if t.dynamic_arrays(first, r.decals_np, r.lights_np, 0):
                raise TechniqueError(f"motion = 'gpu': {t.kind} technique {t.name!r} derives arrays from the items on "
                                     "the host every frame (dynamic_arrays); use motion = 'host'")
        # one per-frame record per ring slot: the command buffer of slot s reads record s, so a
        # frame's write never touches the record a frame still in flight reads
        self.frames = [r.own(ctx.buffer(MOTION_FRAME.itemsize, host_visible=True)) for _ in range(SLOTS)]
        for buf in self.frames:
            buf.write(motion_frame(0))
        self.layout = r.own(gpu.SetLayout(ctx, [(b, "storage_buffer") for b in range(3)]))
        self.passes = []  # (pipeline, [group per slot], params, items)
        for kind, items, target in ((0, decal_items(scene, r.decal_order), r.decals), (1, light_items(scene), r.lights)):
            if not len(items):
                continue
            buf = r.own(ctx.array_buffer(items))
            pipeline = r.own(gpu.ComputePipeline(ctx, gpu.compile_file(SHADER, {"ITEM_KIND": kind}), [self.layout],
                                                 push_bytes=MOTION_PARAMS.itemsize))
            groups = [r.own(gpu.BindGroup(self.layout, {0: f, 1: buf, 2: target})) for f in self.frames]
            params = np.zeros(1, MOTION_PARAMS)
            params["params"] = (len(items), 0, 0, 0)
            self.passes.append((pipeline, groups, params, len(items)))
        self.host_bytes = 0

    def record(self, cmd, slot: int, ts):
        for pipeline, groups, params, n in self.passes:
            cmd.bind(pipeline, [groups[slot]])
            cmd.push(pipeline, params)
            cmd.dispatch((n + GROUP - 1) // GROUP)
        cmd.barrier()
        cmd.timestamp(ts, "frame/motion")

    def prepare(self, frame: int) -> int:
        slot = frame % SLOTS
        record = motion_frame(frame)
        self.frames[slot].write(record)
        self.host_bytes = record.nbytes
        return slot
