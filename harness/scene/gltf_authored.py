"""Decals and point lights authored as named objects in a glTF, the way the Hansen & Peters
poster's scenes were made in Blender: an object named DECAL... is a decal box, one named
POINT_LIGHT... a point light. They are markers, so their meshes are not scene geometry.

Decal nodes are named ``DECAL.<weight>.<layer>[.<material>]``, optionally followed by Blender's
copy number (``.001``, ``.002``, ... on a duplicated object).

* weight: a number > 0, its decimal point written '.' or ','. The poster split the name on '.'
  (writing decimal weights with ','); here the weight may hold a '.' too, so the last number is
  the layer and everything between ``DECAL.`` and it is the weight: ``DECAL.0.5.1`` and
  ``DECAL.0,5.1`` are weight 0.5 on layer 1, ``DECAL.1.2`` is weight 1 on layer 2. A last
  three-digit token is Blender's copy number while a weight and a layer remain before it:
  ``DECAL.0.5.1.001`` is ``DECAL.0.5.1``, but ``DECAL.1.001`` is weight 1 on layer 1.
* layer: an integer below MAX_LAYERS.
* material: optionally a name of the scene's decal materials (splat, ring, stripes, crack by
  default); without one, the first. A name rather than an index, so it is never read as a number.

The box is the node's world transform applied to Blender's default cube, which spans [-1, 1]^3:
the centre is the node's translation, and its 3x3 part is rotation x positive scales, the
rotation's columns being the decal's local x, y, z and the scales its half extents (a unit-scale
node has half extents 1). Local +z is the projection axis and points out of the decorated
surface. A sheared transform (a rotated child of a non-uniformly scaled parent), a mirrored one
(a negative scale) or a zero scale is an error naming the node. The node's mesh, where it has
one, must be that cube (POSITION bounds [-1, 1]^3): a scale applied into the mesh (Blender's
Apply Scale) would otherwise be lost without a word. Opacity is 1.

Point light nodes are named ``POINT_LIGHT`` or ``POINT_LIGHT.<anything>`` (the rest is not read:
Blender's copy numbers). The light is at the node's world position, white, and its reach is the
box: the radius is the node's largest world scale (Blender's default cube and UV sphere have
radius 1 at unit scale), so I = tau * r^2 with the poster's tau, as for a KHR_lights_punctual
range. A POINT_LIGHT node that also carries a KHR_lights_punctual light is that light
(harness.scene.gltf_lights reads it), not a second one.

Like a file's KHR_lights_punctual lights, these are the scene's own decals and lights: they come
with the scene, and generated ones (--decals N, --lights N) replace them.
"""
from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.constants import PAPER_TAU

from .decals import MAX_LAYERS, MIN_HALF_EXTENT, Decals
from .gltf_document import world_matrices
from .gltf_lights import EXTENSION
from .lights import Lights
from .validation import MAX_COORDINATE, ORTHONORMAL_TOL, SceneError

DECAL, POINT_LIGHT = "DECAL", "POINT_LIGHT"
_WEIGHT = re.compile(r"\d+(?:[.,]\d*)?|[.,]\d+")
_COPY_NUMBER = re.compile(r"\d{3}")
# How far a marker mesh's bounds may be from Blender's unit-sized defaults.
_UNIT_TOL = 1e-3


@dataclass
class Authored:
    decals: Decals
    lights: Lights
    markers: tuple[int, ...]  # the nodes whose meshes are markers, left out of the geometry


def _kind(node: dict) -> str | None:
    name = node.get("name")
    if not isinstance(name, str):
        return None
    for kind in (DECAL, POINT_LIGHT):
        if name == kind or name.startswith(kind + "."):
            return kind
    return None


def _short(text: str) -> str:
    """A name's token for a message: a 310-digit weight is not repeated whole."""
    return repr(text) if len(text) <= 24 else repr(text[:12] + "..." + text[-6:]) + f" ({len(text)} characters)"


def _decal_fields(where: str, name: str, materials: tuple[str, ...]) -> tuple[float, int, int]:
    """(weight, layer, material index) from a DECAL node's name."""
    tokens = name.split(".")[1:]
    if len(tokens) >= 3 and _COPY_NUMBER.fullmatch(tokens[-1]):
        tokens = tokens[:-1]
    material = tokens.pop() if tokens and tokens[-1][:1].isalpha() else None
    if len(tokens) < 2:
        raise SceneError(f"{where}: expected DECAL.<weight>.<layer>[.<material>], e.g. DECAL.1.0 or DECAL.0.5.2.ring")
    weight, layer = ".".join(tokens[:-1]), tokens[-1]
    if not _WEIGHT.fullmatch(weight) or not 0 < float(weight.replace(",", ".")) <= MAX_COORDINATE:
        # past the bound every scene quantity keeps, a weight is inf in the GPU's float32
        raise SceneError(f"{where}: weight = {_short(weight)}: expected a number > 0 and at most "
                         f"{MAX_COORDINATE:g} (decimal point '.' or ',')")
    if not layer.isdigit() or int(layer) >= MAX_LAYERS:
        raise SceneError(f"{where}: layer = {layer!r}: expected an integer in 0..{MAX_LAYERS - 1}")
    if material is not None and material not in materials:
        raise SceneError(f"{where}: material = {material!r}: not a decal material of the scene "
                         f"({', '.join(materials)})")
    return float(weight.replace(",", ".")), int(layer), 0 if material is None else materials.index(material)


def _box(where: str, world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, rotation, scales) of a node's world transform: its 3x3 part as rotation x
    positive scales, or a SceneError saying why it is not one."""
    m = world[:3, :3]
    scales = np.linalg.norm(m, axis=0)
    if not np.all(np.isfinite(scales)):  # gltf_document refuses these; a caller's own matrix may hold them
        raise SceneError(f"{where}: scale = {np.round(scales, 6).tolist()}: must be finite")
    if scales.min() < MIN_HALF_EXTENT:
        raise SceneError(f"{where}: scale = {np.round(scales, 6).tolist()}: a zero scale (a flat box)")
    r = m / scales
    if np.abs(r.T @ r - np.eye(3)).max() > ORTHONORMAL_TOL:
        raise SceneError(f"{where}: its transform is sheared (a rotated child of a non-uniformly scaled "
                         "parent?): a box needs a rotation and positive scales")
    if np.linalg.det(r) < 0:
        raise SceneError(f"{where}: its transform is mirrored (a negative scale): a box needs a rotation "
                         "and positive scales")
    u, _, vt = np.linalg.svd(r)  # the nearest exact rotation, so the decal validates
    return world[:3, 3].copy(), u @ vt, scales


def _check_marker_mesh(where: str, doc: dict, node: dict, kind: str) -> None:
    """A decal's mesh is Blender's default cube, a light's has radius 1 (a cube or a UV sphere),
    by its POSITION bounds (which glTF requires)."""
    meshes, accessors = doc.get("meshes", []), doc.get("accessors", [])
    m = node.get("mesh")
    if not isinstance(m, int) or not 0 <= m < len(meshes) or not isinstance(meshes[m], dict):
        return  # no mesh (an empty in Blender), or a malformed one that the mesh loader reports
    prims = meshes[m].get("primitives", [])
    for prim in prims if isinstance(prims, list) else []:
        attrs = prim.get("attributes", {}) if isinstance(prim, dict) else {}
        acc = attrs.get("POSITION") if isinstance(attrs, dict) else None
        if not isinstance(acc, int) or not 0 <= acc < len(accessors) or not isinstance(accessors[acc], dict):
            continue
        bounds = accessors[acc].get("min"), accessors[acc].get("max")
        if not all(isinstance(b, list) and len(b) == 3 and all(isinstance(x, (int, float)) for x in b)
                   for b in bounds):
            continue  # no bounds to read the size from (glTF requires them; trimesh reports the rest)
        lo, hi = np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64)
        if kind == DECAL:
            bad = np.abs(lo + 1).max() > _UNIT_TOL or np.abs(hi - 1).max() > _UNIT_TOL
            shape = "Blender's default cube [-1, 1]^3"
        else:
            bad = abs(max(np.abs(lo).max(), np.abs(hi).max()) - 1) > _UNIT_TOL
            shape = "of radius 1 (Blender's default cube or UV sphere)"
        if bad:
            raise SceneError(f"{where}: its mesh spans {lo.tolist()}..{hi.tolist()}, not {shape}: the size is "
                             "read from the node's scale, so keep it there (do not apply it to the mesh)")


def authored_items(path: Path, doc: dict, materials: tuple[str, ...]) -> Authored:
    """The DECAL and POINT_LIGHT nodes of a glTF document (format in the module docstring), in
    node order; `materials` are the scene's decal material names."""
    nodes = doc.get("nodes", [])
    marked = [(i, kind) for i, n in enumerate(nodes) if (kind := _kind(n))]
    if not marked:
        return Authored(Decals.empty(), Lights.empty(), ())
    worlds = world_matrices(doc, path)
    decals, lights = [], []
    for i, kind in marked:
        node = nodes[i]
        where = f"{path}: node {i} ({_short(node['name'])})"
        if kind == DECAL:
            weight, layer, material = _decal_fields(where, node["name"], materials)
            _check_marker_mesh(where, doc, node, kind)
            decals.append((*_box(where, worlds[i]), weight, layer, material))
            continue
        _check_marker_mesh(where, doc, node, kind)
        if EXTENSION in (node.get("extensions") or {}):
            continue  # a KHR_lights_punctual light, which gltf_lights reads
        radius = np.linalg.norm(worlds[i][:3, :3], axis=0).max()
        if not (np.isfinite(radius) and radius > 0):
            raise SceneError(f"{where}: scale = {radius:g}: a light's radius is its largest scale, "
                             "so it must be a number > 0")
        lights.append((worlds[i][:3, 3], PAPER_TAU * radius * radius))
    out_decals, out_lights = Decals.empty(), Lights.empty()
    if decals:
        center, rotation, half_extents, weight, layer, material = (np.array(c) for c in zip(*decals))
        out_decals = Decals(center=center, rotation=rotation, half_extents=half_extents, layer=layer,
                            weight=weight, material=material, opacity=np.ones(len(decals)))
    if lights:
        position, intensity = (np.array(c) for c in zip(*lights))
        out_lights = Lights(position=position, color=np.ones((len(lights), 3)), intensity=intensity)
    return Authored(out_decals, out_lights, tuple(i for i, _ in marked))


def without_meshes(path: Path, doc: dict, nodes) -> bytes:
    """The file's bytes with the meshes of `nodes` taken off them (their transforms and children
    kept), for the mesh loader to read instead of the file."""
    drop = set(nodes)
    doc = {**doc, "nodes": [{k: v for k, v in n.items() if k != "mesh"} if i in drop else n
                            for i, n in enumerate(doc.get("nodes", []))]}
    body = json.dumps(doc).encode()
    if path.suffix.lower() != ".glb":
        return body
    data = path.read_bytes()  # gltf_json has checked the header and the JSON chunk
    version, = struct.unpack_from("<I", data, 4)
    rest = data[20 + struct.unpack_from("<I", data, 12)[0]:]  # the binary chunk, unchanged
    body += b" " * (-len(body) % 4)  # chunks are 4-byte aligned; JSON is padded with spaces
    return (struct.pack("<4sII", b"glTF", version, 20 + len(body) + len(rest))
            + struct.pack("<II", len(body), 0x4E4F534A) + body + rest)
