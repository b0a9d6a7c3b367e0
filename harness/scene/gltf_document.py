"""A glTF file's JSON document, read and checked before anything else uses it, and its node
transforms.

Everything the scene loaders read from the document (the node tree and its transforms, the
KHR_lights_punctual declarations, node names and extensions) is checked here for type, shape and
range, so a malformed file is one SceneError naming the file, the field and the value, instead
of an AttributeError deep in a reader or a message of trimesh's about something else. Values
are held to what float32 on the GPU can take (validation.MAX_COORDINATE). What trimesh alone
reads (accessors, buffers, images) is left to trimesh.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .validation import MAX_COORDINATE, SceneError, format_value, read_scene_file

LIGHTS_EXTENSION = "KHR_lights_punctual"
# Top-level arrays of a glTF document (glTF 2.0, 5.17): each must be a list where present.
_ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "cameras", "images", "materials", "meshes",
           "nodes", "samplers", "scenes", "skins", "textures")
# How far a node's rotation quaternion may be from unit length (the specification requires unit;
# exporters write float32, off by ~1e-7).
QUATERNION_TOL = 1e-3


def gltf_json(path: Path) -> dict:
    """The checked JSON document of a .gltf, or of a .glb's first chunk."""
    path = Path(path)
    data = read_scene_file(path)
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
    except RecursionError:
        raise SceneError(f"{path}: glTF JSON nested too deeply to read") from None
    if not isinstance(doc, dict):
        raise SceneError(f"{path}: glTF JSON is not an object")
    check_document(path, doc)
    return doc


def _is_index(v: Any, n: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n


def _numbers(v: Any, n: int) -> bool:
    return (isinstance(v, list) and len(v) == n
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v))


def _short(value: Any) -> str:
    """format_value, cut short: a whole node or array in a message would be pages long."""
    s = format_value(value)
    return s if len(s) <= 120 else s[:117] + "..."


def check_document(path: Path, doc: dict) -> None:
    """SceneError naming the first malformed part that the loaders read (module docstring)."""
    def err(where: str, value: Any, what: str) -> SceneError:
        return SceneError(f"{path}: {where} = {_short(value)}: {what}")

    for key in _ARRAYS:
        if key in doc and not isinstance(doc[key], list):
            raise err(key, doc[key], "must be a list")
    count = {key: len(doc.get(key, [])) for key in _ARRAYS}
    ext = doc.get("extensions", {})
    if not isinstance(ext, dict):
        raise err("extensions", ext, "must be an object")
    khr = ext.get(LIGHTS_EXTENSION, {})
    if not isinstance(khr, dict):
        raise err(f"extensions.{LIGHTS_EXTENSION}", khr, "must be an object with a list 'lights'")
    lights = khr.get("lights", [])
    if not isinstance(lights, list):
        raise err(f"extensions.{LIGHTS_EXTENSION}.lights", lights, "must be a list")
    for i, light in enumerate(lights):
        if not isinstance(light, dict):
            raise err(f"light {i}", light, "must be an object (type, color, intensity, range)")
    if "scene" in doc and not _is_index(doc["scene"], count["scenes"]):
        raise err("scene", doc["scene"], f"no such scene (the file has {count['scenes']})")
    for i, sc in enumerate(doc.get("scenes", [])):
        if not isinstance(sc, dict):
            raise err(f"scene {i}", sc, "must be an object")
        roots = sc.get("nodes", [])
        if not isinstance(roots, list) or not all(_is_index(r, count["nodes"]) for r in roots):
            raise err(f"scene {i}: nodes", roots, f"must be a list of node indices below {count['nodes']}")
    parent: dict[int, int] = {}
    for i, node in enumerate(doc.get("nodes", [])):
        _check_node(err, i, node, count)
        for c in node.get("children", []):
            if c in parent:
                raise err(f"node {i}: children", node["children"], f"node {c} is already a child of node "
                                                                    f"{parent[c]} (a node has one parent)")
            parent[c] = i


def _check_node(err, i: int, node: Any, count: dict) -> None:
    where = f"node {i}"
    if not isinstance(node, dict):
        raise err(where, node, "must be an object")
    if "name" in node and not isinstance(node["name"], str):
        raise err(f"{where}: name", node["name"], "must be a string")
    children = node.get("children", [])
    if not isinstance(children, list) or not all(_is_index(c, count["nodes"]) and c != i for c in children):
        raise err(f"{where}: children", children, f"must be a list of other node indices below {count['nodes']}")
    for key, array in (("mesh", "meshes"), ("camera", "cameras"), ("skin", "skins")):
        if key in node and not _is_index(node[key], count[array]):
            raise err(f"{where}: {key}", node[key], f"no such {key} (the file has {count[array]})")
    for key, n in (("translation", 3), ("scale", 3), ("rotation", 4), ("matrix", 16)):
        if key not in node:
            continue
        v = node[key]
        if not _numbers(v, n):
            raise err(f"{where}: {key}", v, f"must be {n} numbers")
        a = np.asarray(v, np.float64)
        if not np.all(np.isfinite(a)):
            raise err(f"{where}: {key}", v, "must be finite")
        if np.abs(a).max() > MAX_COORDINATE:
            raise err(f"{where}: {key}", v, f"beyond +-{MAX_COORDINATE:g} (float32 on the GPU cannot hold it)")
        if key == "rotation" and abs(np.linalg.norm(a) - 1.0) > QUATERNION_TOL:
            raise err(f"{where}: rotation", v, f"must be a unit quaternion [x, y, z, w] (length "
                                               f"{format_value(float(np.linalg.norm(a)))})")
    ext = node.get("extensions", {})
    if not isinstance(ext, dict):
        raise err(f"{where}: extensions", ext, "must be an object")
    if LIGHTS_EXTENSION in ext:
        li = ext[LIGHTS_EXTENSION]
        if not isinstance(li, dict):
            raise err(f"{where}: extensions.{LIGHTS_EXTENSION}", li, "must be an object {\"light\": index}")
        if not _is_index(li.get("light"), 1 << 62):
            raise err(f"{where}: {LIGHTS_EXTENSION}.light", li.get("light"), "must be a light index (an integer >= 0)")


def local_matrix(node: dict) -> np.ndarray:
    """A (checked) node's 4x4 local transform."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major in glTF
    m = np.eye(4)
    x, y, z, w = np.asarray(node.get("rotation", (0.0, 0.0, 0.0, 1.0)), np.float64)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m[:3, :3] = r * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)[None, :]
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def world_matrices(doc: dict, path: Path | str = "glTF") -> dict[int, np.ndarray]:
    """Every node's world transform (a checked document: one parent per node, indices in range);
    a cycle, or a chain of transforms beyond float32's reach, is a SceneError naming the node."""
    nodes = doc.get("nodes", [])
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    out: dict[int, np.ndarray] = {}
    for start in range(len(nodes)):
        chain, i = [], start
        while i not in out:  # walk up to a known ancestor (or the root), then down: no recursion
            if i in chain:
                raise SceneError(f"{path}: node {i}: its children lead back to it (the nodes form a cycle)")
            chain.append(i)
            if i not in parent:
                break
            i = parent[i]
        for j in reversed(chain):
            m = local_matrix(nodes[j])
            out[j] = out[parent[j]] @ m if j in parent else m
            if not np.all(np.abs(out[j]) <= MAX_COORDINATE):  # also catches inf and nan
                raise SceneError(f"{path}: node {j}: its world transform (its and its parents' translation, "
                                 f"rotation and scale) reaches {format_value(float(np.nanmax(np.abs(out[j]))))}, "
                                 f"beyond +-{MAX_COORDINATE:g}")
    return out
