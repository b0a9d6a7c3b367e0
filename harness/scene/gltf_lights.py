"""Point lights authored in a glTF file (the KHR_lights_punctual extension), so a level with
its own lights is benchmarked with them.

The extension declares lights in `extensions.KHR_lights_punctual.lights` (type, color,
intensity, range) and places them with nodes (`node.extensions.KHR_lights_punctual.light`);
a light's world position is its node's world transform applied to the origin. Only point lights
are modelled here. The extension's `range` is the distance at which the light reaches zero: it
becomes the light's cut-off radius, r = sqrt(I / tau) with the poster's tau, so I = tau * range^2;
without a range the file's intensity is used as I directly.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from techniques.constants import PAPER_TAU

from .gltf_document import LIGHTS_EXTENSION as EXTENSION
from .gltf_document import gltf_json, world_matrices
from .lights import Lights
from .validation import MAX_COORDINATE, SceneError, format_value

__all__ = ["EXTENSION", "gltf_json", "punctual_lights"]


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
    pos, col, inten = [], [], []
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
        # the range is the cut-off radius, so I = tau * range^2 must stay within float32 too
        if rng is not None and not (_number(rng) and 0 < rng <= MAX_COORDINATE and PAPER_TAU * float(rng) ** 2 <= MAX_COORDINATE):
            raise SceneError(f"{name}: range = {format_value(rng)}: expected a number > 0 and at most "
                             f"{format_value((MAX_COORDINATE / PAPER_TAU) ** 0.5)} (the cut-off radius)")
        pos.append(worlds[node][:3, 3])
        col.append(np.asarray(c, np.float64))
        inten.append(PAPER_TAU * float(rng) ** 2 if rng is not None else float(i))
    return Lights(position=np.array(pos, np.float64), color=np.array(col, np.float32),
                  intensity=np.array(inten, np.float32))
