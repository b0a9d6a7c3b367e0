"""The declared configuration: every knob of a run (the workload and the frame configuration)
and every key of a sweep's [protocol], each one harness.schema Knob with its type, default,
allowed values, help, flag and where it goes (a SceneSpec field, a FrameConfig field). The
command-line flags of `render` and `compare`, the sweep axes and their checks, the defaults of
harness.workload.SceneSpec, harness.render.frame_config.FrameConfig and harness.measure.Protocol,
the typed sweep point (harness.point.Point) and the spec reference (docs/specs.md) all come from
here, so a knob is one declaration.

The knobs of placed items (decals, decal_size, ..., seed) are declared in harness.scene.item_knobs,
which the scene files below this module read too, and are put among the knobs here.

Technique parameters are declared by each technique (techniques.base.Param, a Knob too) and
reach every command the same way: `--param KIND.TECHNIQUE.KEY=VALUE`, or [decal_params.TECH]
in a sweep.
"""
from __future__ import annotations

import argparse
from dataclasses import replace

from harness.constants import (BLEND_MODES, DEFAULT_SIZE, DEPTH_FORMATS, FALLOFFS, MAX_REFLECTION_BOUNCES, MOTION_PATHS,
                               PAPER_TAU, SHADING_PATHS, SHADING_STAGES, WARMUP_WINDOW)
from harness.scene import item_knobs as items
from harness.scene.up_axis import UP_CHOICES
from harness.scene.validation import SceneError
from harness.schema import (ConfigError, Knob, add_flag, as_bool, as_float, as_float_or_none, as_int,  # noqa: F401
                            as_str)


# -- bounds of a flag declared outside this module (harness.scene_args.add_checked) ---------------
def at_least(lo, strict=False) -> dict:
    return {"low": lo, "low_open": strict}


def in_range(lo, hi) -> dict:
    return {"low": lo, "high": hi}


def one_of(choices) -> dict:
    return {"choices": tuple(choices)}


def parse_resolution(text: str) -> tuple[int, int]:
    """(width, height) of WIDTHxHEIGHT: the one parser, for flags and sweep points alike."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SceneError(f"--resolution {text!r}: expected WIDTHxHEIGHT, e.g. 320x180") from None
    if w < 1 or h < 1 or w > 16384 or h > 16384:
        raise SceneError(f"--resolution {text!r}: width and height must be in 1..16384")
    return w, h


def resolution_check(v):
    try:
        parse_resolution(v)
    except SceneError:
        return "expected WIDTHxHEIGHT, e.g. 320x180 (each 1..16384)"
    return None


def technique_check(kind):
    def check(v):
        import techniques
        known = techniques.names(kind)
        return None if v in known else f"unknown {kind} technique; registered: {', '.join(known)}"
    return check


def registered(kind):
    def text():
        import techniques
        return "registered: " + ", ".join(techniques.names(kind))
    return text


# The axis schema: `since` is the version that added a knob. A point of an older version could
# not set it, so point_id leaves a knob of a later version out while it is at its default: the
# committed output folders keep their point ids (and resume) as knobs are added.
#   1 the first sweeps   2 depth_format   3 shading   4 placement   5 camera
#   6 moving, spawn_per_frame, travel   7 up   8 motion

_KNOBS = (
    Knob("scene", as_str, "floor", "built-in scene (floor, arena, mirror-floor), a .glb/.gltf/.obj or a .toml",
         scene=True),
    Knob("up", as_str, "auto", "up axis of a mesh file, turned to +y: auto (glTF +y by its spec; OBJ detected "
         "from its horizontal faces, else +y), " + ", ".join(UP_CHOICES[1:]) + " (a negative one as --up=-z)",
         choices=UP_CHOICES, since=7, scene=True),
    Knob("resolution", as_str, "x".join(map(str, DEFAULT_SIZE)), "WIDTHxHEIGHT", rule=resolution_check,
         allowed="WIDTHxHEIGHT, e.g. 320x180 (each 1..16384)", scene=True),
    items.DECALS, items.DECAL_SIZE, items.ROTATION, items.LAYERS, items.LIGHTS, items.LIGHT_INTENSITY,
    items.LIGHT_HEIGHT,
    Knob("tau", as_float, PAPER_TAU, "light cut-off threshold: r = sqrt(I / tau)", low=0, low_open=True,
         frame="tau"),
    Knob("falloff", as_str, "windowed", "light falloff: " + " | ".join(FALLOFFS), choices=FALLOFFS, frame="falloff"),
    Knob("decal_technique", as_str, "brute-force", "decal technique", rule=technique_check("decals"),
         allowed=registered("decals"), flag="--technique", frame="decals"),
    Knob("light_technique", as_str, "brute-force", "light technique", rule=technique_check("lights"),
         allowed=registered("lights"), frame="lights"),
    Knob("blend", as_str, "ordered", "decal blending: " + " | ".join(BLEND_MODES), choices=BLEND_MODES,
         frame="blend"),
    Knob("placement", as_str, "auto", "where items land: area (area-weighted on visible surfaces), pixels "
         "(uniform over visible pixels), auto (area for built-in scenes, pixels for loaded meshes)",
         choices=("auto", "area", "pixels"), since=4, scene=True),
    Knob("camera", as_str, "", "viewpoint: a name of the scene's [cameras.NAME], or px,py,pz:tx,ty,tz[:fov_deg] "
         "(empty: the scene's own camera)", since=5, scene=True),
    items.SEED,
    Knob("moving", as_float, 0.0, "fraction of the decals and lights that move every frame (a moving scene)",
         low=0, high=1, since=6, scene=True),
    Knob("spawn_per_frame", as_int, 0, "decals re-placed every frame, oldest first (a moving scene)", low=0,
         since=6, scene=True),
    Knob("travel", as_float, 1.0, "radius of a moving item's circle, in the item's half sizes", low=0, since=6,
         scene=True),
    Knob("depth_format", as_str, "d32", "depth buffer: " + " | ".join(DEPTH_FORMATS), choices=DEPTH_FORMATS,
         since=2, frame="depth_format"),
    Knob("shading", as_str, "deferred", "shading path: " + " | ".join(SHADING_PATHS), choices=SHADING_PATHS,
         since=3, frame="shading"),
    Knob("motion", as_str, "host", "where a moving scene's items move: host (numpy, uploaded every frame) | gpu "
         "(a compute pass, frame/motion)", choices=MOTION_PATHS, since=8, frame="motion"),
)
# The knobs by name: the sweep axes (every one), in declaration order. Everything reads this
# registry, so a knob added to it is a flag, a sweep key and a documented key at once.
KNOB: dict[str, Knob] = {k.name: k for k in _KNOBS}

# Frame settings that are flags of the commands that render but not sweep axes.
FRAME_OPTIONS: dict[str, Knob] = {k.name: k for k in (
    Knob("reflection_roughness", as_float, 0.1, "surfaces below this roughness reflect", low=0, low_open=True,
         high=1, frame="reflection_roughness"),
    Knob("reflection_bounces", as_int, 2, "reflection rays per pixel at most", low=1, high=MAX_REFLECTION_BOUNCES,
         frame="reflection_bounces"),
    Knob("shading_stage", as_str, "auto", "what the shading pass of deferred / visibility-buffer runs in: "
         + " | ".join(SHADING_STAGES), choices=SHADING_STAGES, frame="shading_stage"),
)}


def frame_knobs() -> list[Knob]:
    """Every declared knob that sets a FrameConfig field."""
    return [k for k in (*KNOB.values(), *FRAME_OPTIONS.values()) if k.frame]


def frame_default(field: str):
    """The declared default of a FrameConfig field."""
    return next(k.default for k in frame_knobs() if k.frame == field)


# What names a configuration (technique + mode) rather than a workload.
CONFIG_KEYS = ("decal_technique", "blend", "light_technique", "falloff")

# -- the sweep protocol: how each point is measured ([protocol] of a spec; harness.measure.Protocol)
# Upper bounds of what a count can mean: more rounds or frames than these never finish on any
# device, and the task list is built before the first measurement.
MAX_ROUNDS = 1000
MAX_FRAMES = 10000
PROTOCOL: dict[str, Knob] = {k.name: k for k in (
    Knob("warmup", as_int, 1, "frames rendered before each measured batch (the minimum when warmup_tol > 0)",
         low=0),
    Knob("frames", as_int, 10, "measured frames (a sweep: per point and round)", low=1, high=MAX_FRAMES),
    Knob("rounds", as_int, 3, "every point once per round, rounds interleaved so drift hits all points alike",
         low=1, high=MAX_ROUNDS),
    Knob("error", as_bool, True, "image error against the brute-force reference (one untimed render per point)"),
    Knob("counters", as_bool, True, "work counters (candidates, true overlaps, ...) from one untimed render per "
         "point"),
    Knob("max_reference_work", as_float, 2e9, "pixels x items above which the reference render is skipped (the "
         "row says so)", low=0),
    Knob("max_work", as_float_or_none, None, "brute-force points above this many pixels x items are skipped (a "
         "status row); none: no limit", low=0),
    # Warm-up until steady (harness/timing.py): `warmup` is then the minimum number of frames;
    # warmup_tol = 0 keeps the fixed count (CPU devices, tests).
    Knob("warmup_tol", as_float, 0.0, f"warm up until {WARMUP_WINDOW} frames agree within this fraction (0: the "
         "fixed count `warmup`)", low=0, high=1, high_open=True),
    Knob("warmup_ms", as_float, 0.0, "... and at least this much GPU time has passed", low=0),
    Knob("warmup_max_s", as_float, 2.0, "... giving up after this many seconds (recorded as warmup_unconverged)",
         low=0, low_open=True),
    Knob("max_point_s", as_float_or_none, None, "GPU seconds the measured frames of one point and round may take; "
         "fewer frames (>= 3) past it; none: no limit", low=0, low_open=True),
    Knob("calibrate", as_bool, False, "device calibration (harness/calibrate.py) at the sweep's first resolution, "
         "into run.json"),
)}


# Flags of the commands that are neither an axis nor a [protocol] key.
COMMAND_OPTIONS: dict[str, Knob] = {k.name: k for k in (
    Knob("device", as_str, None, "substring of the Vulkan device name to use (@N: the Nth device); none: the most "
         "GPU-like (discrete, integrated, virtual, then CPU)"),
    # refit-decay follows one moving scene for this long: a count of frames of motion (the decay
    # it measures needs hundreds), not measured frames per point, so it has its own default
    replace(PROTOCOL["frames"], name="motion_frames", default=1000, help="frames of motion to render",
            flag="--frames"),
)}


def declared(name: str) -> Knob:
    """The declaration of a flag's knob: an axis, a frame option, a [protocol] key or a command option."""
    return KNOB.get(name) or FRAME_OPTIONS.get(name) or PROTOCOL.get(name) or COMMAND_OPTIONS[name]


def add_arguments(p: argparse.ArgumentParser, names) -> None:
    """One flag per declared knob in `names`, validated as it is parsed."""
    for n in names:
        add_flag(p, declared(n))


def add_overrides(p: argparse.ArgumentParser, names, of: str) -> None:
    """Flags that override a declared knob of a spec (`of` says whose: "the spec's"): default None,
    so the spec's value (the declared default where it sets none) holds; checked as they are parsed."""
    for n in names:
        knob = declared(n)
        add_flag(p, knob, default=None, help=f"override {of} {knob.name} ({knob.allowed_text()})")


def from_args(a: argparse.Namespace, names) -> dict:
    return {n: getattr(a, n) for n in names}


def parse_params(items: list[str]) -> dict:
    """KIND.TECHNIQUE.KEY=VALUE (VALUE as JSON, else a string) -> {(kind, tech): {key: value}},
    every technique registered and every value checked against its declaration."""
    import json
    import re

    import techniques
    from techniques.base import TechniqueError
    out: dict = {}
    for it in items or []:
        # a technique name may hold dots (tiled-2.5d): the key is what follows the last dot before "="
        m = re.fullmatch(r"(decals|lights)\.([A-Za-z0-9_.-]+)\.([A-Za-z0-9_]+)=(.*)", it)
        if not m:
            raise ValueError(f"--param {it!r}: expected KIND.TECHNIQUE.KEY=VALUE, e.g. decals.clustered.capacity=512")
        kind, tech, key, val = m.groups()
        if tech not in techniques.names(kind):
            raise ValueError(f"--param {it!r}: unknown {kind} technique {tech!r}; registered: "
                             f"{', '.join(techniques.names(kind))}")
        try:
            val = json.loads(val)
        except json.JSONDecodeError:
            pass
        out.setdefault((kind, tech), {})[key] = val
    for (kind, tech), d in out.items():
        try:
            techniques.get(kind, tech).checked_params(d)
        except TechniqueError as exc:
            raise ValueError(f"--param: {exc}") from None
    return out
