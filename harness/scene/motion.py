"""Moving scenes: what a frame of a dynamic scene looks like, as a closed form of its frame index.

A seeded fraction `moving` of the decals and of the lights moves every frame:
* a moving decal slides on a circle in its own footprint plane (its local x, y axes: along the
  surface it was placed on) and turns about its projection axis;
* a moving light circles in the horizontal plane (world x, z) about where it was placed.
The circle's radius is `travel` x the item's half size (a decal: the mean of its footprint's
half extents; a light: a quarter of its cut-off radius at the paper's tau), one turn in
TURN_FRAMES frames from a per-item phase, so frame 0 is the scene as placed.

`spawn_per_frame` k > 0 also re-places decals, the way a game recycles a fixed pool of decals:
frame f (f >= 1) re-places slots (f-1)k .. fk-1 (mod n), oldest first; re-placement e takes
placement e mod P of a second, independent scatter of P placements (the pool). With P = n + 1
(what build_scene makes) slot i's j-th re-placement takes placement (i - j) mod P: another one on
every pass, so the scene keeps changing (with P = n it would repeat itself after one pass over
the slots, and a refit would stop decaying). A re-placed decal keeps its slot's layer,
weight, material and opacity, so the blend order (and the packed order of every technique) never
changes; only where the boxes are does.

Every frame is a pure function of (scene, frame index): each technique and the reference see the
same frame whatever they rendered before, and `scene_at` gives a moving frame as a static scene
for the reference (and for checks that a dynamic renderer's frame f equals a static build of it).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from harness.constants import PAPER_TAU

from .decals import Decals
from .lights import Lights
from .validation import MAX_COORDINATE, SceneError, format_value

TURN_FRAMES = 120   # frames per circle of a moving item (2 s at 60 frames a second)
SPIN_TURNS = 0.25   # turns of a moving decal about its projection axis per circle
LIGHT_HALF_SIZE = 0.25  # a light's half size for `travel`: this fraction of its cut-off radius
# The frame whose image is compared with the reference in a moving scene: a quarter circle on,
# with 30 x spawn_per_frame decals re-placed.
EVAL_FRAME = TURN_FRAMES // 4


@dataclass(frozen=True, eq=False)
class Motion:
    """How a scene moves: set by `with_motion`, read by `decals_at` / `lights_at`."""
    moving: float
    spawn_per_frame: int
    travel: float
    decals: Decals            # the decals as placed (frame 0)
    lights: Lights            # the lights as placed (frame 0)
    decal_moves: np.ndarray   # (n,) bool
    decal_phase: np.ndarray   # (n,) radians
    light_moves: np.ndarray   # (m,) bool
    light_phase: np.ndarray   # (m,) radians
    pool: Decals | None       # placements that re-placed decals take, in turn

    @property
    def active(self) -> bool:
        return bool(self.decal_moves.any() or self.light_moves.any() or self.spawn_per_frame)

    def describe(self) -> str:
        return (f"moving {self.moving:g}: {int(self.decal_moves.sum())} of {len(self.decals)} decals and "
                f"{int(self.light_moves.sum())} of {len(self.lights)} lights move (travel {self.travel:g}), "
                f"{self.spawn_per_frame if self.pool is not None else 0} decals re-placed a frame")


def check_motion(moving: float, spawn_per_frame: int, travel: float, label=lambda k, v: f"{k} = {v}"):
    if not (isinstance(moving, (int, float)) and 0.0 <= moving <= 1.0):
        raise SceneError(f"{label('moving', format_value(moving))}: must be a fraction in [0, 1]")
    if isinstance(spawn_per_frame, bool) or not isinstance(spawn_per_frame, (int, np.integer)) or spawn_per_frame < 0:
        raise SceneError(f"{label('spawn_per_frame', format_value(spawn_per_frame))}: must be an integer >= 0")
    if not (isinstance(travel, (int, float)) and math.isfinite(travel) and travel >= 0):
        raise SceneError(f"{label('travel', format_value(travel))}: must be a number >= 0")


def with_motion(scene, moving: float, spawn_per_frame: int = 0, travel: float = 1.0, seed: int = 0,
                pool: Decals | None = None, label=lambda k, v: f"{k} = {v}"):
    """The scene with a Motion (None where nothing moves). `pool`: the placements re-placed decals
    take (needed when spawn_per_frame > 0; e.g. a second scatter with another seed). Errors name
    a value by `label(name, value)`."""
    check_motion(moving, spawn_per_frame, travel, label)
    n, m = len(scene.decals), len(scene.lights)
    if spawn_per_frame > n:  # a frame re-places each slot at most once; more overflows the event count
        raise SceneError(f"{label('spawn_per_frame', format_value(spawn_per_frame))}: more than the scene's {n} "
                         f"decals: a frame re-places each decal at most once; use at most {n}")
    if spawn_per_frame and (pool is None or len(pool) == 0) and n:
        raise SceneError(f"spawn_per_frame = {spawn_per_frame}: re-placing decals needs a pool of placements")
    rng = np.random.default_rng([seed, 0x6D6F7665])  # "move": independent of the placement's stream
    decal_moves, light_moves = rng.random(n) < moving, rng.random(m) < moving
    _check_reach(scene, pool if spawn_per_frame else None, decal_moves, light_moves, travel, label)
    motion = Motion(moving=float(moving), spawn_per_frame=int(spawn_per_frame), travel=float(travel),
                    decals=scene.decals, lights=scene.lights, decal_moves=decal_moves,
                    decal_phase=rng.uniform(0, 2 * np.pi, n), light_moves=light_moves,
                    light_phase=rng.uniform(0, 2 * np.pi, m), pool=pool if spawn_per_frame and n else None)
    return dataclasses.replace(scene, motion=motion if motion.active else None)


def _check_reach(scene, pool, decal_moves, light_moves, travel: float, label):
    """A moving item's circle stays within the coordinate bound every static item keeps
    (MAX_COORDINATE: float32 on the GPU squares distances); past it the positions overflow to
    inf and NaN in the middle of a run."""
    reach, what = 0.0, ""
    with np.errstate(over="ignore", invalid="ignore"):
        if decal_moves.any():
            sets = [scene.decals.subset(decal_moves)] + ([pool] if pool is not None and len(pool) else [])
            for d in sets:
                h = d.half_extents.astype(np.float64)
                r = travel * 0.5 * float((h[:, 0] + h[:, 1]).max())
                far = float(np.abs(d.center.astype(np.float64)).max()) + r
                if not far <= reach:
                    reach, what = far, f"a moving decal's circle (radius {r:g})"
        if light_moves.any():
            li = scene.lights.subset(light_moves)
            r = travel * LIGHT_HALF_SIZE * float(li.radius(PAPER_TAU).astype(np.float64).max())
            far = float(np.abs(li.position.astype(np.float64)).max()) + r
            if not far <= reach:
                reach, what = far, f"a moving light's circle (radius {r:g})"
    if not reach <= MAX_COORDINATE:
        raise SceneError(f"{label('travel', format_value(travel))}: {what} reaches {reach:g}, beyond "
                         f"+-{MAX_COORDINATE:g} (float32 on the GPU cannot hold it); use a smaller travel")


def _circle(phase: np.ndarray, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) offsets on a unit circle from the item's start at `phase`: zero at frame 0."""
    a = phase + 2 * np.pi * frame / TURN_FRAMES
    return np.cos(a) - np.cos(phase), np.sin(a) - np.sin(phase)


def _placed(motion: Motion, frame: int) -> Decals:
    """The decals with re-placed slots at `frame`: slot i's latest re-placement is event
    e = i + n * floor((f k - 1 - i) / n) (if e >= 0), which takes pool placement e mod len(pool)."""
    d, k = motion.decals, motion.spawn_per_frame
    if not k or frame <= 0:
        return d
    n = len(d)
    i = np.arange(n)
    events = frame * k  # re-placements made by the end of this frame
    last = i + n * np.floor_divide(events - 1 - i, n)
    hit = last >= 0
    if not hit.any():
        return d
    src = last[hit] % len(motion.pool)
    out = {nm: getattr(d, nm).copy() for nm in ("center", "rotation", "half_extents")}
    for nm in out:
        out[nm][hit] = getattr(motion.pool, nm)[src]
    return dataclasses.replace(d, **out)


def decals_at(motion: Motion, frame: int) -> Decals:
    d = _placed(motion, frame)
    mv = motion.decal_moves
    if not mv.any():
        return d
    every = bool(mv.all())  # whole arrays, not masked copies, when everything moves
    pick = (lambda a: a) if every else (lambda a: a[mv])
    c, s = _circle(pick(motion.decal_phase), frame)
    rot = pick(d.rotation)  # float32: the offsets are a few sizes long, the centres stay float64
    x, y = rot[:, :, 0], rot[:, :, 1]
    half = pick(d.half_extents)
    r = (motion.travel * 0.5) * (half[:, 0] + half[:, 1])
    offset = (r * c).astype(np.float32)[:, None] * x + (r * s).astype(np.float32)[:, None] * y
    centre = d.center + offset if every else d.center.copy()
    if not every:
        centre[mv] += offset
    spin = 2 * np.pi * SPIN_TURNS * frame / TURN_FRAMES
    cs, sn = np.float32(math.cos(spin)), np.float32(math.sin(spin))
    turned = np.empty_like(rot)  # about local z: x' = cos x + sin y, y' = -sin x + cos y
    turned[:, :, 0] = cs * x + sn * y
    turned[:, :, 1] = cs * y - sn * x
    turned[:, :, 2] = rot[:, :, 2]
    if every:
        rotation = turned
    else:
        rotation = d.rotation.copy()
        rotation[mv] = turned
    return dataclasses.replace(d, center=centre, rotation=rotation)


def lights_at(motion: Motion, frame: int) -> Lights:
    li, mv = motion.lights, motion.light_moves
    if not mv.any():
        return li
    c, s = _circle(motion.light_phase[mv], frame)
    r = motion.travel * LIGHT_HALF_SIZE * li.subset(mv).radius(PAPER_TAU).astype(np.float64)
    pos = li.position.copy()
    pos[mv, 0] += r * c
    pos[mv, 2] += r * s
    return dataclasses.replace(li, position=pos)


def scene_at(scene, frame: int):
    """The scene at `frame` as a static scene (no motion): what a reference renders."""
    m = scene.motion
    if m is None:
        return scene
    return dataclasses.replace(scene, decals=decals_at(m, frame), lights=lights_at(m, frame), motion=None)
