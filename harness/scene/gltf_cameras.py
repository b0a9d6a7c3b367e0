"""Cameras authored in a glTF file: the scene's named viewpoints, the first its default.

A camera node's world transform places the camera; glTF cameras look down their local -z with
+y up (glTF 2.0, 3.10.1). Only perspective cameras are modelled: the suite's projection is a
pinhole one, so the others (orthographic) are skipped with a note, keeping their names (the
cameras after them are named as in the file) and leaving the perspective ones to choose from. The render resolution sets the aspect ratio (the file's `aspectRatio` is not used:
the image is the size asked for), and a camera without `zfar` (glTF's infinite projection) gets
the far plane of the automatic camera, which spans the scene.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .camera import MAX_FOV_DEG, MIN_FOV_DEG, Camera
from .gltf_document import world_matrices
from .validation import MAX_COORDINATE, SceneError, format_value

MAX_FAR = 4 * MAX_COORDINATE  # the far-plane bound of every camera (Camera.validate)


def camera_names(doc: dict, placed) -> list[str]:
    """The name of each (node index, camera index) of `placed`: the node's name, else the
    camera's, else camera<k>; a repeated name gets .1, .2, ... A count per name is kept, so
    thousands of cameras of one name take linear time (a search from .1 each time was quadratic)."""
    taken: set = set()
    next_k: dict = {}
    out = []
    for node_index, camera_index in placed:
        cam = doc["cameras"][camera_index]
        name = str(doc["nodes"][node_index].get("name") or (cam.get("name") if isinstance(cam, dict) else None)
                   or f"camera{len(out)}")
        base, k = name, next_k.get(name, 1)
        while name in taken:
            name, k = f"{base}.{k}", k + 1
        next_k[base] = k
        taken.add(name)
        out.append(name)
    return out


def is_perspective(doc: dict, camera_index: int) -> bool:
    cam = doc["cameras"][camera_index]
    return isinstance(cam, dict) and cam.get("type") == "perspective"


def gltf_cameras(path: Path, doc: dict, template: Camera) -> tuple[dict[str, Camera], list[str]]:
    """({name: Camera} for every node with a perspective camera, in node order (empty where there
    are none), [a note per camera skipped]). `template` gives the resolution and the far plane
    where the file has no zfar."""
    nodes = doc.get("nodes", [])
    placed = [(i, n["camera"]) for i, n in enumerate(nodes) if "camera" in n]
    if not placed:
        return {}, []
    worlds = world_matrices(doc, path)
    out: dict[str, Camera] = {}
    skipped = []
    for (node, ci), name in zip(placed, camera_names(doc, placed)):
        cam = doc["cameras"][ci]
        where = f"{path}: camera {name!r} (node {node}, camera {ci})"
        if not isinstance(cam, dict):
            raise SceneError(f"{where}: must be an object")
        if not is_perspective(doc, ci):
            skipped.append(f"camera {name!r} skipped: type {format_value(cam.get('type'))}, only perspective "
                           "cameras are modelled")
            continue
        per = cam.get("perspective")
        if not isinstance(per, dict):
            raise SceneError(f"{where}: perspective = {format_value(per)}: must be an object (yfov, znear)")
        yfov, znear, zfar = per.get("yfov"), per.get("znear"), per.get("zfar")
        for key, v in (("yfov", yfov), ("znear", znear)):
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
                raise SceneError(f"{where}: perspective.{key} = {format_value(v)}: must be a number > 0")
        fov = math.degrees(yfov)
        if not MIN_FOV_DEG <= fov <= MAX_FOV_DEG:
            raise SceneError(f"{where}: perspective.yfov = {yfov:g} rad ({fov:.3g} degrees): must be in "
                             f"[{MIN_FOV_DEG:g}, {MAX_FOV_DEG:g}] degrees")
        if zfar is not None and not (isinstance(zfar, (int, float)) and not isinstance(zfar, bool)
                                     and math.isfinite(zfar) and zfar > znear):
            raise SceneError(f"{where}: perspective.zfar = {format_value(zfar)}: must be a number > znear ({znear:g})")
        if zfar is not None and zfar > MAX_FAR:
            raise SceneError(f"{where}: perspective.zfar = {format_value(zfar)}: beyond {MAX_FAR:g} (float32 on the "
                             "GPU cannot hold its depth range); give a nearer far plane, or none")
        m = worlds[node]
        # the rotation part only: a scaled camera node looks the same way
        fwd, up = -m[:3, 2], m[:3, 1]
        if not (np.linalg.norm(fwd) > 0 and np.linalg.norm(up) > 0):
            raise SceneError(f"{where}: its node's transform has a zero scale: the view direction is undefined")
        pos = m[:3, 3]
        fwd = fwd / np.linalg.norm(fwd)
        out[name] = dataclasses.replace(template, position=pos.copy(), target=pos + fwd,
                                        up=up / np.linalg.norm(up), fov_y_deg=fov, near=float(znear),
                                        far=float(zfar) if zfar is not None else max(template.far, 2 * float(znear)))
        try:  # what the checks above leave to the camera's own, named as the file names it
            out[name].validate()
        except SceneError as exc:
            raise SceneError(f"{where}: {exc}") from None
    return out, skipped


def turned_camera(cam: Camera, R: np.ndarray) -> Camera:
    """`cam` rotated with the geometry by the proper rotation R (harness.scene.up_axis)."""
    return dataclasses.replace(cam, position=R @ cam.position, target=R @ cam.target, up=R @ cam.up)
