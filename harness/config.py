"""The one declared configuration schema: every knob of a run (the workload and the frame
configuration) with its type, default, allowed values and help. The command-line flags of
`render` and `compare`, the sweep axes and their validation are generated from it, so a knob is
declared here once. Defaults of frame knobs come from harness.render.frame.FrameConfig.

Technique parameters are declared by each technique (techniques.base.Param) and reach every
command the same way: `--param KIND.TECHNIQUE.KEY=VALUE`, or [decal_params.TECH] in a sweep.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, fields
from typing import Any, Callable

from harness.scene.up_axis import UP_CHOICES
from harness.scene.validation import SceneError
from harness.constants import BLEND_MODES, DEPTH_FORMATS, FALLOFFS, MOTION_PATHS, SHADING_PATHS


class ConfigError(ValueError):
    """A knob got a value it cannot take; the message names the knob and the value."""


# -- converters: typed value in, typed value out (TypeError names what was expected) --------------
def as_int(v):
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError("expected an integer")
    return v


def as_float(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError("expected a number")
    v = float(v)
    if not math.isfinite(v):
        raise TypeError("expected a finite number")
    return v


def as_str(v):
    if not isinstance(v, str):
        raise TypeError("expected a string")
    return v


def as_float_or_none(v):
    if v is None or (isinstance(v, str) and v.lower() == "none"):
        return None
    return as_float(v)


def as_bool(v):
    if not isinstance(v, bool):
        raise TypeError("expected true or false")
    return v


_FROM_TEXT = {as_int: int, as_float: float, as_str: str,
              as_float_or_none: lambda s: None if s.lower() == "none" else float(s)}


# -- checks: value -> message or None -------------------------------------------------------------
def at_least(lo, strict=False):
    return lambda v: None if (v > lo if strict else v >= lo) else f"must be {'>' if strict else '>='} {lo:g}"


def in_range(lo, hi):
    return lambda v: None if lo <= v <= hi else f"must be in {lo}..{hi}"


def one_of(choices):
    return lambda v: None if v in choices else f"must be one of {', '.join(choices)}"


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


@dataclass(frozen=True)
class Knob:
    name: str                                   # the sweep key and results column
    convert: Callable[[Any], Any]
    default: Any
    help: str
    check: Callable[[Any], str | None] | None = None
    flag: str | None = None                     # command-line flag (default --name-with-dashes)

    @property
    def cli_flag(self) -> str:
        return self.flag or "--" + self.name.replace("_", "-")

    def validate(self, v, label: str | None = None):
        """The typed, checked value; ConfigError naming the knob (or `label`) and the value."""
        label = label or f"{self.name} ="
        try:
            v = self.convert(v)
        except TypeError as exc:
            raise ConfigError(f"{label} {v!r}: {exc}") from None
        msg = self.check(v) if self.check and v is not None else None
        if msg:
            raise ConfigError(f"{label} {v!r}: {msg}")
        return v

    def from_text(self, text: str, label: str | None = None):
        """A command-line value: parsed by the knob's type, then validated."""
        label = label or self.cli_flag
        try:
            v = _FROM_TEXT[self.convert](text)
        except ValueError:
            kind = {as_int: "an integer", as_float: "a number", as_float_or_none: "a number or none"}
            raise ConfigError(f"{label} {text!r}: expected {kind.get(self.convert, 'a value')}") from None
        return self.validate(v, label)


def _frame_default(name):
    from harness.render.frame import FrameConfig
    return {f.name: f.default for f in fields(FrameConfig)}[name]


KNOBS: tuple[Knob, ...] = (
    Knob("scene", as_str, "floor", "built-in scene (floor, arena, mirror-floor), a .glb/.gltf/.obj or a .toml"),
    Knob("up", as_str, "auto", "up axis of a mesh file, turned to +y: auto (glTF +y by its spec; OBJ detected "
         "from its horizontal faces, else +y), " + ", ".join(UP_CHOICES[1:]) + " (a negative one as --up=-z)",
         one_of(UP_CHOICES)),
    Knob("resolution", as_str, "320x180", "WIDTHxHEIGHT", resolution_check),
    Knob("decals", as_int, 0, "number of decals scattered on visible surfaces", at_least(0)),
    Knob("decal_size", as_float, 0.5, "decal footprint edge length (scene units)", at_least(0, strict=True)),
    Knob("rotation_deg", as_float_or_none, None, "tilt every decal by this angle (degrees; none = on the surface)",
         flag="--rotation"),
    Knob("layers", as_int, 1, "decals spread over this many blend layers", in_range(1, 4)),
    Knob("lights", as_int, 0, "number of point lights above visible surfaces", at_least(0)),
    Knob("light_intensity", as_float, 0.05, "light intensity I (radius sqrt(I / tau))", at_least(0)),
    Knob("light_height", as_float, 0.1, "light height above the surface (scene units)"),
    Knob("tau", as_float, _frame_default("tau"), "light cut-off threshold: r = sqrt(I / tau)",
         at_least(0, strict=True)),
    Knob("falloff", as_str, _frame_default("falloff"), "light falloff: " + " | ".join(FALLOFFS), one_of(FALLOFFS)),
    Knob("decal_technique", as_str, "brute-force", "decal technique", technique_check("decals"), flag="--technique"),
    Knob("light_technique", as_str, "brute-force", "light technique", technique_check("lights")),
    Knob("blend", as_str, _frame_default("blend"), "decal blending: " + " | ".join(BLEND_MODES), one_of(BLEND_MODES)),
    Knob("placement", as_str, "auto", "where items land: area (area-weighted on visible surfaces), pixels "
         "(uniform over visible pixels), auto (area for built-in scenes, pixels for loaded meshes)",
         one_of(("auto", "area", "pixels"))),
    Knob("camera", as_str, "", "viewpoint: a name of the scene's [cameras.NAME], or px,py,pz:tx,ty,tz[:fov_deg] "
         "(empty: the scene's own camera)"),
    Knob("seed", as_int, 0, "seed of the placement", at_least(0)),  # numpy seeds are non-negative
    Knob("moving", as_float, 0.0, "fraction of the decals and lights that move every frame (a moving scene)",
         in_range(0.0, 1.0)),
    Knob("spawn_per_frame", as_int, 0, "decals re-placed every frame, oldest first (a moving scene)", at_least(0)),
    Knob("travel", as_float, 1.0, "radius of a moving item's circle, in the item's half sizes", at_least(0)),
    Knob("depth_format", as_str, _frame_default("depth_format"), "depth buffer: " + " | ".join(DEPTH_FORMATS),
         one_of(DEPTH_FORMATS)),
    Knob("shading", as_str, _frame_default("shading"), "shading path: " + " | ".join(SHADING_PATHS),
         one_of(SHADING_PATHS)),
    Knob("motion", as_str, _frame_default("motion"), "where a moving scene's items move: host (numpy, uploaded "
         "every frame) | gpu (a compute pass, frame/motion)", one_of(MOTION_PATHS)),
)
KNOB = {k.name: k for k in KNOBS}
WORKLOAD = ("scene", "resolution", "decals", "decal_size", "rotation_deg", "layers", "lights", "light_intensity",
            "light_height", "seed", "moving", "spawn_per_frame", "travel")
# What names a configuration (technique + mode) rather than a workload.
CONFIG_KEYS = ("decal_technique", "blend", "light_technique", "falloff")


class _Validated(argparse.Action):
    """Parses and checks a knob's flag; a bad value raises ConfigError (one line, by the CLI)."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, KNOB[self.dest].from_text(values, option_string))


def add_arguments(p: argparse.ArgumentParser, names) -> None:
    """One flag per knob in `names`, validated by the schema as it is parsed."""
    for n in names:
        k = KNOB[n]
        default = "none" if k.default is None else k.default
        p.add_argument(k.cli_flag, dest=n, action=_Validated, default=k.default,
                       help=f"{k.help} (default {default})")


def from_args(a: argparse.Namespace, names) -> dict:
    return {n: getattr(a, n) for n in names}
