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

import json
import struct
from pathlib import Path

import numpy as np

from techniques.constants import PAPER_TAU

from .lights import Lights
from .validation import SceneError

EXTENSION = "KHR_lights_punctual"


def gltf_json(path: Path) -> dict:
    """The JSON document of a .gltf, or of a .glb's first chunk."""
    data = path.read_bytes()
    if path.suffix.lower() == ".glb":
        if len(data) < 20 or data[:4] != b"glTF":
            raise SceneError(f"{path}: not a binary glTF file (no glTF header)")
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != 0x4E4F534A:  # "JSON"
            raise SceneError(f"{path}: binary glTF without a JSON chunk first")
        data = data[20:20 + length]
    try:
        doc = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: glTF JSON cannot be read: {exc}") from None
    if not isinstance(doc, dict):
        raise SceneError(f"{path}: glTF JSON is not an object")
    return doc


def _local_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major in glTF
    m = np.eye(4)
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m[:3, :3] = r * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)[None, :]
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def _world_matrices(doc: dict) -> dict[int, np.ndarray]:
    nodes = doc.get("nodes", [])
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    out: dict[int, np.ndarray] = {}

    def world(i, depth=0):
        if i not in out:
            if depth > len(nodes):
                raise SceneError("glTF nodes form a cycle")
            m = _local_matrix(nodes[i])
            out[i] = world(parent[i], depth + 1) @ m if i in parent else m
        return out[i]
    for i in range(len(nodes)):
        world(i)
    return out


def punctual_lights(path: Path, doc: dict | None = None) -> Lights:
    """The file's point lights (empty when it has none); a malformed light is a SceneError
    naming the light. `doc`: the file's JSON document where the caller has read it already."""
    doc = gltf_json(path) if doc is None else doc
    decl = doc.get("extensions", {}).get(EXTENSION, {}).get("lights", [])
    if not isinstance(decl, list):
        raise SceneError(f"{path}: extensions.{EXTENSION}.lights must be a list")
    placed = [(i, n["extensions"][EXTENSION].get("light")) for i, n in enumerate(doc.get("nodes", []))
              if isinstance(n.get("extensions"), dict) and EXTENSION in n["extensions"]]
    if not placed:
        return Lights.empty()
    worlds = _world_matrices(doc)
    pos, col, inten = [], [], []
    for node, li in placed:
        where = f"{path}: node {node}: {EXTENSION}.light = {li!r}"
        if not isinstance(li, int) or not 0 <= li < len(decl):
            raise SceneError(f"{where}: no such light (the file declares {len(decl)})")
        light = decl[li]
        name = f"{path}: light {li} ({light.get('name', 'unnamed')!r})"
        kind = light.get("type")
        if kind != "point":
            raise SceneError(f"{name}: type {kind!r}: only point lights are modelled")
        c = np.asarray(light.get("color", (1.0, 1.0, 1.0)), np.float64)
        i = light.get("intensity", 1.0)
        rng = light.get("range")
        if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise SceneError(f"{name}: color = {light.get('color')!r}: expected 3 numbers >= 0")
        if isinstance(i, bool) or not isinstance(i, (int, float)) or not np.isfinite(i) or i < 0:
            raise SceneError(f"{name}: intensity = {i!r}: expected a number >= 0")
        if rng is not None and (isinstance(rng, bool) or not isinstance(rng, (int, float)) or not rng > 0):
            raise SceneError(f"{name}: range = {rng!r}: expected a number > 0")
        pos.append(worlds[node][:3, 3])
        col.append(c)
        inten.append(PAPER_TAU * float(rng) ** 2 if rng is not None else float(i))
    return Lights(position=np.array(pos, np.float64), color=np.array(col, np.float32),
                  intensity=np.array(inten, np.float32))
