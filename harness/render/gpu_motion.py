"""Moving scenes with the motion on the GPU (FrameConfig.motion = "gpu"): one compute pass,
frame/motion, evaluates harness/scene/motion.py's closed form for every moving decal and light
(and, with re-placement from the pool, for every decal slot) and writes their records of the
packed arrays in place (shaders/motion.comp). The host's work per frame is one 16-byte record
(the frame's row of a table of angles, and where the re-placements stand); the techniques that
build their structures on the GPU every frame (clustered, implicit-grid, z-binning, brute force, deferred
decals, light volumes) then read the moved arrays with no other host step.

Precision. The host path subtracts the camera in float64 (packing.py) from a float64 centre plus
a float32 offset. Here each moving item carries its frame-0 camera-relative position as float64
split into a float32 high part and the float32 rest (hi + lo), and the pass adds the float32
offset with a two-sum, so the result is the float64 sum rounded once to float32, as on the host
(a float32 base alone would round twice and differ in the last bit, far from the origin by
more). The offset's sin and cos come from per-item cos/sin of the phase and the frame's
cos(w) - 1 and sin(w) (computed on the host in float64, once, for the PERIOD frames after which
the motion repeats; a later frame f takes row f mod PERIOD, the same angles to float64's
rounding): one or two float32 roundings away from the host's float64 values, well under
the 1e-5 the tests allow.

Re-placement (spawn_per_frame k > 0). The pool is uploaded once in the same representation
(MOTION_PLACEMENT: centre as hi + lo, axes, half extents, circle radius), after the slots' own
frame-0 placements, and the pass runs over every packed decal slot, moving or not: it picks the
slot's own placement or the pool placement of its decal's latest re-placement
e = i + n floor((f k - 1 - i) / n) (i: the decal's index in the scene, which re-placement goes by)
and then moves it as above. The host splits f k (a Python integer: no overflow at any frame) into
a n + b (0 <= b < n) and writes b, (n a) mod P and whether a >= 1 in the frame's record; the
shader's floor is then a or a - 1 (i < b or not: no division of a negative numerator) and e mod P
needs no product (every term < n + 2P, so n, P < 2^30 suffice). A non-moving slot's centre is
hi + lo, which rounds to the float64 centre rounded once, as the host's.

The acceleration-structure techniques (ray-query, ray-tracing-pipeline) derive their build
input from the moved arrays on the GPU too (techniques/as_boxes.py: pass "boxes", and "sort" on
rebuild frames), so with the usual techniques the host writes the one record and nothing per item
(`host_bytes`). What only the host does is refused, not done on the host behind the pass's back:
a technique that derives arrays on the host every frame (Technique.dynamic_arrays not empty with
motion = "gpu"; none of the built-in techniques does).
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

from harness import gpu
from harness.scene.motion import LIGHT_HALF_SIZE, SPIN_TURNS, TURN_FRAMES, scene_at

from harness.constants import PAPER_TAU
from .dynamic import SLOTS
from harness.layout import (DECAL_AXES, ITEM_KINDS, MOTION_FRAME, MOTION_ITEM, MOTION_PARAMS, MOTION_PLACEMENT,
                            MOTION_SLOT, MOTION_TURN)

SHADER = "motion.comp"
GROUP = 64  # local_size_x of shaders/motion.comp
# Frames after which circles and spins are where they started: the rows of the table of angles.
PERIOD = int(TURN_FRAMES * Fraction(SPIN_TURNS).limit_denominator().denominator)
# A period only if the spin is a whole number of turns over it: a table of angles would be wrong
# past its first period for a spin that is no simple fraction of a turn per circle.
assert (PERIOD * SPIN_TURNS / TURN_FRAMES).is_integer(), "SPIN_TURNS must be a simple fraction"


def motion_turns() -> np.ndarray:
    """The table of angles: row f, the circle's angle step and the decals' spin at frame f."""
    f = np.arange(PERIOD, dtype=np.float64)
    w = 2 * np.pi * f / TURN_FRAMES
    spin = 2 * np.pi * SPIN_TURNS * f / TURN_FRAMES
    out = np.zeros(PERIOD, MOTION_TURN)
    # cos(w) - 1 as -2 sin^2(w/2): exact near w = 0, where the subtraction would cancel
    out["circle"] = np.stack([-2.0 * np.sin(w / 2) ** 2, np.sin(w), np.cos(spin), np.sin(spin)], axis=1)
    return out


def motion_frame(frame: int, decals: int = 0, spawn_per_frame: int = 0, pool: int = 1) -> np.ndarray:
    """The per-frame record: the frame's row of the table and, with re-placement of n = `decals`
    slots from a pool of `pool`, where the frame's f k re-placements stand (f k = a n + b)."""
    rec = np.zeros(1, MOTION_FRAME)
    passes, b = divmod(frame * spawn_per_frame, decals) if decals else (0, 0)
    rec["frame"] = (frame % PERIOD, b, (decals * passes) % pool, passes >= 1)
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


def replacement_slots(scene, order: np.ndarray) -> np.ndarray:
    """MOTION_SLOT records of every decal slot, in packed order (w: the decal's index in the
    scene, which the re-placements count in)."""
    m = scene.motion
    out = np.zeros(len(order), MOTION_SLOT)
    phase = m.decal_phase[order]
    out["phase"][:, 0], out["phase"][:, 1], out["phase"][:, 2] = np.cos(phase), np.sin(phase), m.decal_moves[order]
    out["phase"][:, 3] = order.astype(np.uint32).view(np.float32)
    return out


def placements(decals, travel: float, camera_position: np.ndarray) -> np.ndarray:
    """MOTION_PLACEMENT records of `decals` (a Decals): where a re-placed slot can be."""
    out = np.zeros(len(decals), MOTION_PLACEMENT)
    hi, lo = _split(decals.center - camera_position)
    half = decals.half_extents
    out["base_hi"][:, :3], out["base_lo"][:, :3] = hi, lo
    out["base_hi"][:, 3] = (travel * 0.5) * (half[:, 0] + half[:, 1])  # float32, as the host's
    for k, axis in enumerate(DECAL_AXES):
        out[axis][:, :3], out[axis][:, 3] = decals.rotation[:, :, k], half[:, k]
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
        first = scene_at(scene, 0)
        for t in r.techniques.values():  # the pre-flight refused those that say follows_gpu_motion = False
            assert not t.dynamic_arrays(first, r.decals_np, r.lights_np, 0), f"{t.kind}/{t.name}: follows_gpu_motion"
        n = len(r.decal_order)
        self.replacing = (n, m.spawn_per_frame, len(m.pool)) if m.pool is not None else (0, 0, 1)
        # one per-frame record per ring slot: the command buffer of slot s reads record s, so a
        # frame's write never touches the record a frame still in flight reads
        self.frames = [r.own(ctx.buffer(MOTION_FRAME.itemsize, host_visible=True)) for _ in range(SLOTS)]
        for buf in self.frames:
            buf.write(motion_frame(0, *self.replacing))
        turns = r.own(ctx.array_buffer(motion_turns()))
        # (ITEM_KIND, items, invocations, push constants' y z, target, what REPLACE binds more)
        if m.pool is not None:  # every slot; its own placements (packed order), then the pool's
            own = placements(m.decals.subset(r.decal_order), m.travel, scene.camera.position)
            pool = placements(m.pool, m.travel, scene.camera.position)
            decal_pass = (ITEM_KINDS["decals"], replacement_slots(scene, r.decal_order), n, (n % len(m.pool), len(m.pool)), r.decals,
                          {"MotionPlacements": r.own(ctx.array_buffer(np.concatenate([own, pool])))})
        else:
            items = decal_items(scene, r.decal_order)
            decal_pass = (ITEM_KINDS["decals"], items, len(items), (0, 0), r.decals, {})
        items = light_items(scene)
        self.passes = []  # (pipeline, [group per slot], params, invocations)
        light_pass = (ITEM_KINDS["lights"], items, len(items), (0, 0), r.lights, {})
        for kind, items, count, yz, target, replacing in (decal_pass, light_pass):
            if not count:
                continue
            replace = int(bool(replacing))
            spv = gpu.compile_file(SHADER, {"ITEM_KIND": kind, "REPLACE": replace})
            layout = r.own(gpu.SetLayout.declared(ctx, "motion pass", {SHADER: spv}, 0))
            pipeline = r.own(gpu.ComputePipeline(ctx, spv, [layout], push_bytes=MOTION_PARAMS.itemsize))
            buf = r.own(ctx.array_buffer(items))
            # motion.comp's names: the records it reads, the packed array it writes
            names = {"MotionItems" if not replace else "MotionSlots": buf, "MotionTurns": turns,
                     "Decals" if kind == ITEM_KINDS["decals"] else "Lights": target, **replacing}
            groups = [r.own(gpu.BindGroup(layout, {"MotionFrameBlock": f, **names})) for f in self.frames]
            params = np.zeros(1, MOTION_PARAMS)
            params["params"] = (count, *yz, 0)
            self.passes.append((pipeline, groups, params, count))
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
        record = motion_frame(frame, *self.replacing)
        self.frames[slot].write(record)
        self.host_bytes = record.nbytes
        return slot
