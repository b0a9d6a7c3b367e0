"""What the frame uploads, packed as the shaders read it: decals in blend order (the Decal
struct), lights, the triangle soup and the frame uniforms, as records of the dtypes in
harness.layout. Positions are
camera-relative: subtracted in float64 before the cast to float32, so scenes far from the origin
keep their precision (docs/hard_cases.md)."""
from __future__ import annotations

import numpy as np

from harness.scene import Scene

from harness.constants import D2_CLAMP
from harness.layout import DECAL, DECAL_AXES, DECAL_BYTES, FRAME_UNIFORMS, LIGHT, LIGHT_BYTES, TRIANGLE_BYTES, VERTEX


def item_limits(device_limits: dict) -> dict:
    """The most items of each kind one storage buffer of this device holds (Scene.validate keys)."""
    r = device_limits["max_storage_buffer_range"]
    return {"max_decals": r // DECAL_BYTES, "max_lights": r // LIGHT_BYTES, "max_triangles": r // TRIANGLE_BYTES}


def pack_decals(scene: Scene, order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Decals in blend order as DECAL records, camera-relative. Returns (packed, order) with
    order[i] = original index of packed decal i. `order`: a blend order already known (the
    frames of a moving scene keep frame 0's: layers and weights stay)."""
    d = scene.decals
    order = d.sort_order().astype(np.int64) if order is None else order
    out = np.zeros(len(order), DECAL)
    out["center"][:, :3] = d.center[order] - scene.camera.position  # float64 subtraction, then cast
    out["center"][:, 3] = d.weight[order]
    rot = d.rotation[order]
    for k, axis in enumerate(DECAL_AXES):  # the three axes: columns of R
        out[axis][:, :3] = rot[:, :, k]
        out[axis][:, 3] = d.half_extents[order, k]
    out["info"] = np.stack([d.material[order], d.layer[order], order,
                            d.opacity[order].astype(np.float32).view(np.uint32)], axis=1)
    return out, order


def pack_lights(scene: Scene, tau: float) -> np.ndarray:
    li = scene.lights
    out = np.zeros(len(li), LIGHT)
    out["pos_radius"][:, :3] = li.position - scene.camera.position
    out["pos_radius"][:, 3] = li.radius(tau)
    out["color_intensity"][:, :3] = li.color
    out["color_intensity"][:, 3] = li.intensity
    return out


def pack_geometry(scene: Scene) -> np.ndarray:
    """The triangle soup as VERTEX records, three a triangle."""
    g = scene.geometry
    idx = g.indices.reshape(-1)
    out = np.zeros(idx.size, VERTEX)
    out["pos_mat"][:, :3] = g.positions[idx] - scene.camera.position
    out["pos_mat"][:, 3] = np.repeat(g.material, 3).astype(np.uint32).view(np.float32)
    out["normal"][:, :3] = g.normals[idx]
    return out


def frame_uniforms(scene: Scene, cfg) -> np.ndarray:
    """The frame's uniform block, one FRAME_UNIFORMS record; cfg: the FrameConfig."""
    cam = scene.camera
    view = np.eye(4)
    view[:3, :3] = cam.view_rotation()
    view_proj = cam.projection() @ view
    u = np.zeros(1, FRAME_UNIFORMS)
    u["view_proj"] = view_proj.T  # GLSL matrices are column-major
    u["inv_view_proj"] = np.linalg.inv(view_proj).T
    u["sun_dir"] = (*scene.sun_direction, scene.ambient)
    u["sun_color"] = (*scene.sun_color, 1.0)
    u["counts"] = (len(scene.decals), len(scene.lights), cam.width, cam.height)
    u["params"] = (cfg.tau, 1.0 if scene.angle_fade else 0.0, D2_CLAMP, 0.0)
    return u
