"""Lights: point lights (position, colour, intensity) and their influence radius."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .validation import ItemArrays, MAX_COORDINATE, SceneError, check_magnitude, format_value, raise_at

# field: (dtype, shape of one element); one table drives coercion, empty(), concat(), subset()
# and validate(), so a new Lights field cannot be forgotten in one of them.
_LIGHT_FIELDS = {
    "position": (np.float64, (3,)),
    "color": (np.float32, (3,)),
    "intensity": (np.float32, ()),
    # A light's own cut-off radius, where it has one (a glTF KHR_lights_punctual `range`); 0: the
    # radius follows from the intensity, sqrt(I / tau). Authored lights keep their intensity in
    # the file's units, so their reach cannot be derived from it.
    "range": (np.float32, ()),
}


@dataclass(eq=False)
class Lights(ItemArrays):
    FIELDS, PREFIX = _LIGHT_FIELDS, "lights"
    position: np.ndarray  # (M,3) float64
    color: np.ndarray  # (M,3) float32
    intensity: np.ndarray  # (M,) float32
    range: np.ndarray | None = None  # (M,) float32; None: all 0 (radius from the intensity)

    def __post_init__(self) -> None:
        if self.range is None:
            self.range = np.zeros(np.shape(self.intensity)[:1], np.float32)
        super().__post_init__()

    def radius(self, tau: float) -> np.ndarray:
        """(M,) float32 influence radius: the light's own range where it has one, else where
        I/d^2 falls to tau, sqrt(I/tau)."""
        try:
            t = float(tau)
        except (TypeError, ValueError):
            raise SceneError(f"lights.radius tau = {format_value(tau)}: must be a number > 0") from None
        if not (math.isfinite(t) and t > 0):
            raise SceneError(f"lights.radius tau = {format_value(tau)}: must be > 0")
        r = self._radius64(t)
        check_radius(r, self.intensity, tau, "tau =")
        return r.astype(np.float32)

    def _radius64(self, tau: float) -> np.ndarray:
        with np.errstate(divide="ignore", over="ignore"):
            return np.where(self.range > 0, self.range.astype(np.float64), np.sqrt(self.intensity.astype(np.float64) / tau))

    def validate(self) -> None:
        self.check_fields()
        check_magnitude("lights.position", self.position)
        check_magnitude("lights.intensity", self.intensity)
        c = self.color
        raise_at("lights.color", c, c < 0, "must be >= 0")
        i = self.intensity
        raise_at("lights.intensity", i, i < 0, "must be >= 0")
        raise_at("lights.range", self.range, self.range < 0, "must be >= 0 (0: radius from the intensity)")


def check_radius(radius: np.ndarray, intensity: np.ndarray, tau: float, label: str) -> None:
    """Cut-off radii sqrt(I / tau) within MAX_COORDINATE, else a SceneError naming `label` (how
    the caller names tau: `--tau`, `tau =`) and the first light: a tiny tau makes every radius
    infinite in float32, and every technique would then cull nothing, silently."""
    r = np.asarray(radius, np.float64)
    bad = np.flatnonzero(~(r <= MAX_COORDINATE))
    if bad.size:
        i = int(bad[0])
        raise SceneError(f"{label} {format_value(float(tau))}: light {i}'s radius sqrt(I / tau) = "
                         f"{format_value(r[i])} (intensity {format_value(float(intensity[i]))}) is beyond "
                         f"{MAX_COORDINATE:g}; use a larger tau")


def check_tau(lights: Lights, tau: float, label: str) -> None:
    """check_radius for every light of a scene at `tau` (before anything is rendered)."""
    if len(lights) and math.isfinite(tau) and tau > 0:
        check_radius(lights._radius64(tau), lights.intensity, tau, label)
