"""The declared knobs of placed decals and lights: their defaults and bounds, written once.

A run's item knobs (``decals``, ``decal_size``, ``rotation_deg``, ``layers``, ``lights``,
``light_intensity``, ``light_height``, ``seed``) are these declarations: harness.config puts them
among its knobs, so they are flags, sweep axes and documented keys there. A scene file's
``[decals]`` / ``[lights]`` keys (harness.scene.toml_scene) and scatter_decals / scatter_lights
read the same declarations. They live in the scene package, not in harness.config, because
harness.config sits above the scenes (it imports them) and the scene files need them.

The columns of explicit items (``layer``, ``weight``, ``material``, ``opacity``, a light's
``color``) declare their defaults only: their bounds are the scene model's (Decals.validate,
Lights.validate), which checks items of every source (a scene file, a glTF, a generator) alike.
"""
from __future__ import annotations

from harness.schema import Knob, as_bool, as_float, as_float_or_none, as_int

from .decals import MAX_LAYERS, MIN_HALF_EXTENT
from .validation import MAX_COORDINATE

# -- the run's knobs (harness.config KNOB): help, flag and `scene` as a run states them ---------
DECALS = Knob("decals", as_int, 0, "number of decals scattered on visible surfaces", low=0, scene=True)
# sizes and intensities are multiplied by the scene's scale later: the bound is what float32 holds
DECAL_SIZE = Knob("decal_size", as_float, 0.5, "decal footprint edge length (scene units)", low=0, low_open=True,
                  high=MAX_COORDINATE, scene=True)
ROTATION = Knob("rotation_deg", as_float_or_none, None, "tilt every decal by this angle (degrees; none = on the "
                "surface)", flag="--rotation", scene=True)
LAYERS = Knob("layers", as_int, 1, "decals spread over this many blend layers", low=1, high=MAX_LAYERS, scene=True)
LIGHTS = Knob("lights", as_int, 0, "number of point lights above visible surfaces", low=0, scene=True)
LIGHT_INTENSITY = Knob("light_intensity", as_float, 0.05, "light intensity I (radius sqrt(I / tau))", low=0,
                       high=MAX_COORDINATE, scene=True)
LIGHT_HEIGHT = Knob("light_height", as_float, 0.1, "light height above the surface (scene units)",
                    low=-MAX_COORDINATE, high=MAX_COORDINATE, scene=True)
SEED = Knob("seed", as_int, 0, "seed of the placement", low=0, scene=True)  # numpy seeds are non-negative

RUN_KNOBS = (DECALS, DECAL_SIZE, ROTATION, LAYERS, LIGHTS, LIGHT_INTENSITY, LIGHT_HEIGHT, SEED)

# -- what only a scene file's generated items (and scatter_decals / scatter_lights) set ---------
SIZE_JITTER = Knob("size_jitter", as_float, 0.0, "each decal's size scaled by U[1 - j, 1 + j]", low=0, high=1,
                   high_open=True)
# the box's depth as a fraction of its footprint edge; past 1 / MIN_HALF_EXTENT no box is valid
THICKNESS = Knob("thickness", as_float, 0.25, "decal box depth as a fraction of its footprint edge", low=0,
                 low_open=True, high=1 / MIN_HALF_EXTENT)
INTENSITY_JITTER = Knob("intensity_jitter", as_float, 0.0, "each light's intensity scaled by U[1 - j, 1 + j]",
                        low=0, high=1, high_open=True)
VISIBLE_ONLY = Knob("visible_only", as_bool, True, "place only on what the camera sees")

# A scene file's generated tables, by their keys (the file says `size`, the run `decal_size`).
GENERATED_DECALS = {"count": DECALS, "size": DECAL_SIZE, "size_jitter": SIZE_JITTER, "rotation_deg": ROTATION,
                    "thickness": THICKNESS, "layers": LAYERS, "seed": SEED, "visible_only": VISIBLE_ONLY}
GENERATED_LIGHTS = {"count": LIGHTS, "height": LIGHT_HEIGHT, "intensity": LIGHT_INTENSITY,
                    "intensity_jitter": INTENSITY_JITTER, "seed": SEED, "visible_only": VISIBLE_ONLY}

# -- explicit items' columns: defaults only (bounds: the scene model's validate) ------------------
LAYER = Knob("layer", as_int, 0, "a decal's blend layer")
WEIGHT = Knob("weight", as_float, 1.0, "a decal's blend weight")
MATERIAL = Knob("material", as_int, 0, "a decal's material index")
OPACITY = Knob("opacity", as_float, 1.0, "a decal's opacity")
COLOR = Knob("color", as_float, 1.0, "each channel of a light's colour")
DECAL_COLUMNS = {k.name: k for k in (LAYER, WEIGHT, MATERIAL, OPACITY)}


def default_half_extents() -> tuple[float, float, float]:
    """An explicit decal's half extents when the file gives none: a generated decal's of the
    default size and thickness (size/2, size/2, thickness * size/2)."""
    half = DECAL_SIZE.default / 2
    return half, half, THICKNESS.default * half
