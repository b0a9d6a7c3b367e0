"""Scene: everything a technique renders (geometry, materials, camera, decals, lights, sun and
ambient light), its validation against device limits, and with_decals / with_lights."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .decals import DecalMaterials, Decals
from .geometry import Geometry, Materials
from .lights import Lights
from .validation import UNIT_TOL, SceneError, coerce, format_value

# Scene.validate(limits) keys and the count each one bounds.
_LIMIT_KEYS = {"max_decals": "decals", "max_lights": "lights", "max_triangles": "triangles"}


@dataclass(eq=False)
class Scene:
    name: str
    geometry: Geometry
    materials: Materials
    camera: Camera
    decals: Decals
    lights: Lights
    decal_materials: DecalMaterials
    sun_direction: np.ndarray  # (3,) float64 unit, TOWARDS the sun
    sun_color: np.ndarray  # (3,) float32
    ambient: float
    angle_fade: bool = True
    # Where the camera came from: False for a mesh framed automatically from its bounds, which
    # placement (harness.placement) may replace by a viewpoint that sees the level.
    camera_authored: bool = True
    # The scene's size in the built-in scenes' units (decal sizes, light heights and radii are
    # multiplied by it); None: measured from the view (loaded meshes without a declared scale).
    scale: float | None = 1.0
    # Named viewpoints (TOML [cameras.NAME]), chosen by name with --camera.
    cameras: dict = dataclasses.field(default_factory=dict)
    # What loading decided for the user to know, one line each (e.g. a mesh's up axis and why).
    notes: tuple[str, ...] = ()
    # How generated decals and lights are placed when a count is asked for (--decals N): a
    # scene's own recipe (TOML [decals] placement / [lights] box; harness.raycast), e.g.
    # {"decals": {"placement": "raycast", "extents": [..]}, "lights": {"box": [lo, hi], ...}}; and
    # under "own" a file's generated [decals] / [lights] counts (toml_scene.OWN_ITEMS), placed by
    # harness.workload.build_scene once the viewpoint and the scale are known.
    placement: dict = dataclasses.field(default_factory=dict)
    # How the decals and lights move from frame to frame (harness.scene.motion); None: static.
    # Set last (with_motion), after the decals and lights: it keeps frame 0's arrays.
    motion: object | None = None

    def __post_init__(self) -> None:
        self.sun_direction = coerce("sun_direction", self.sun_direction, np.float64)
        self.sun_color = coerce("sun_color", self.sun_color, np.float32)

    def validate(self, limits: dict | None = None) -> None:
        """Raise SceneError on the first problem found."""
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"name = {format_value(self.name)}: must be a non-empty string")
        self.camera.validate()
        self.materials.validate()
        self.geometry.validate(len(self.materials))
        self.decal_materials.validate()
        self.decals.validate(len(self.decal_materials))
        self.lights.validate()
        sd = self.sun_direction
        if sd.shape != (3,) or not np.all(np.isfinite(sd)):
            raise SceneError(f"sun_direction = {format_value(sd)}: must be 3 finite numbers")
        if abs(np.linalg.norm(sd) - 1.0) > UNIT_TOL:
            raise SceneError(f"sun_direction = {format_value(sd)}: must be unit length")
        sc = self.sun_color
        if sc.shape != (3,) or not np.all(np.isfinite(sc)) or np.any(sc < 0):
            raise SceneError(f"sun_color = {format_value(sc)}: must be 3 finite numbers >= 0")
        m = self.motion
        if m is not None and (len(m.decals) != len(self.decals) or len(m.lights) != len(self.lights)):
            raise SceneError(f"motion: made for {len(m.decals)} decals and {len(m.lights)} lights, the scene has "
                             f"{len(self.decals)} and {len(self.lights)} (with_motion must come after them)")
        amb = self.ambient
        if not isinstance(amb, (int, float, np.number)) or not math.isfinite(amb) or amb < 0:
            raise SceneError(f"ambient = {format_value(amb)}: must be a finite number >= 0")
        if limits:
            counts = {"decals": len(self.decals), "lights": len(self.lights),
                      "triangles": self.geometry.num_triangles}
            for key, lim in limits.items():
                if key not in _LIMIT_KEYS:
                    raise SceneError(f"limits.{key} = {format_value(lim)}: unknown limit "
                                     f"(known: {', '.join(sorted(_LIMIT_KEYS))})")
                if lim is None:
                    continue
                what = _LIMIT_KEYS[key]
                if counts[what] > int(lim):
                    raise SceneError(f"{what}: {counts[what]} > device limit {int(lim)}")


def with_decals(scene: Scene, decals: Decals) -> Scene:
    return dataclasses.replace(scene, decals=decals)


def with_lights(scene: Scene, lights: Lights) -> Scene:
    return dataclasses.replace(scene, lights=lights)
