"""Point lights authored in a glTF file (the KHR_lights_punctual extension), so a level with
its own lights is benchmarked with them.

The extension declares lights in `extensions.KHR_lights_punctual.lights` (type, color,
intensity, range) and places them with nodes (`node.extensions.KHR_lights_punctual.light`);
a light's world position is its node's world transform applied to the origin. Only point lights
are modelled here. The file's intensity (candela) and colour are kept. The extension's `range`
is the distance at which the light reaches zero, with a smooth window recommended for the
falloff: it becomes the light's own cut-off radius (Lights.range), which the windowed falloff
reaches zero at. A light without a range has the suite's radius, r = sqrt(I / tau).
`describe` says what was kept and converted, for `render` to print.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.constants import PAPER_TAU

from .gltf_document import LIGHTS_EXTENSION as EXTENSION
from .gltf_document import gltf_json, world_matrices
from .lights import Lights
from .validation import MAX_COORDINATE, SceneError, format_value

__all__ = ["EXTENSION", "describe", "gltf_json", "punctual_lights"]


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def punctual_lights(path: Path, doc: dict | None = None) -> Lights:
    """The file's point lights (empty when it has none); a malformed light is a SceneError
    naming the light. `doc`: the file's (checked, harness.scene.gltf_document) JSON document
    where the caller has read it already."""
    doc = gltf_json(path) if doc is None else doc
    decl = doc.get("extensions", {}).get(EXTENSION, {}).get("lights", [])
    placed = [(i, n["extensions"][EXTENSION]["light"]) for i, n in enumerate(doc.get("nodes", []))
              if EXTENSION in n.get("extensions", {})]
    if not placed:
        return Lights.empty()
    worlds = world_matrices(doc, path)
    pos, col, inten, reach = [], [], [], []
    for node, li in placed:
        where = f"{path}: node {node}: {EXTENSION}.light = {li!r}"
        if not 0 <= li < len(decl):
            raise SceneError(f"{where}: no such light (the file declares {len(decl)})")
        light = decl[li]
        name = f"{path}: light {li} ({light.get('name', 'unnamed')!r})"
        kind = light.get("type")
        if kind != "point":
            raise SceneError(f"{name}: type {kind!r}: only point lights are modelled")
        c = light.get("color", [1.0, 1.0, 1.0])
        i = light.get("intensity", 1.0)
        rng = light.get("range")
        if not (isinstance(c, list) and len(c) == 3 and all(_number(x) and 0 <= x <= MAX_COORDINATE for x in c)):
            raise SceneError(f"{name}: color = {format_value(c)}: expected 3 numbers in [0, {MAX_COORDINATE:g}]")
        if not (_number(i) and 0 <= i <= MAX_COORDINATE):
            raise SceneError(f"{name}: intensity = {format_value(i)}: expected a number in [0, {MAX_COORDINATE:g}]")
        if rng is not None and not (_number(rng) and 0 < rng <= MAX_COORDINATE):
            raise SceneError(f"{name}: range = {format_value(rng)}: expected a number > 0 and at most "
                             f"{MAX_COORDINATE:g} (the cut-off radius)")
        pos.append(worlds[node][:3, 3])
        col.append(np.asarray(c, np.float64))
        inten.append(float(i))
        reach.append(float(rng) if rng is not None else 0.0)
    return Lights(position=np.array(pos, np.float64), color=np.array(col, np.float32),
                  intensity=np.array(inten, np.float32), range=np.array(reach, np.float32))


def _list(values) -> str:
    """Up to 8 numbers as "6.0 / 8.0 / 10.0", then how many more."""
    shown = " / ".join(f"{v:.3g}" if v < 1e4 else f"{v:.3e}" for v in values[:8])
    return shown + (f" (and {len(values) - 8} more)" if len(values) > 8 else "")


def describe(path: Path, lights: Lights, tau: float = PAPER_TAU) -> str | None:
    """One line: how many of the file's lights were read and what became of intensity and range
    (None without lights)."""
    if not len(lights):
        return None
    ranged = lights.range > 0
    parts = ["intensity kept (candela) and colour"]
    if ranged.any():
        parts.append(f"range -> windowed cut-off radius {_list(lights.range[ranged].tolist())}")
    if (~ranged).any():
        r = np.sqrt(lights.intensity[~ranged].astype(np.float64) / tau)
        parts.append(f"no range -> radius sqrt(I / tau) = {_list(r.tolist())} at tau {tau:g}")
    return f"lights: {len(lights)} from {Path(path).name} ({EXTENSION}): {', '.join(parts)}"
