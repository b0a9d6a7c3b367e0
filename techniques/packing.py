"""What the frame uploads, packed as the shaders read it: decals in blend order (the Decal
struct, 80 bytes), lights (32 bytes), the triangle soup and the frame uniforms. Positions are
camera-relative: subtracted in float64 before the cast to float32, so scenes far from the origin
keep their precision (docs/hard_cases.md)."""
from __future__ import annotations

import numpy as np

from harness.scene import Scene

from .constants import D2_CLAMP

# Bytes of one item as the shaders' structs hold it (shaders/include/frame.glsl).
DECAL_BYTES, LIGHT_BYTES, TRIANGLE_BYTES = 80, 32, 96


def item_limits(device_limits: dict) -> dict:
    """The most items of each kind one storage buffer of this device holds (Scene.validate keys)."""
    r = device_limits["max_storage_buffer_range"]
    return {"max_decals": r // DECAL_BYTES, "max_lights": r // LIGHT_BYTES, "max_triangles": r // TRIANGLE_BYTES}


def pack_decals(scene: Scene, order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Decals in blend order as the shader's Decal struct (80 bytes), camera-relative.
    Returns (packed, order) with order[i] = original index of packed decal i. `order`: a blend
    order already known (the frames of a moving scene keep frame 0's: layers and weights stay)."""
    d = scene.decals
    order = d.sort_order().astype(np.int64) if order is None else order
    n = len(order)
    out = np.zeros((n, 20), dtype=np.float32)
    out[:, 0:3] = d.center[order] - scene.camera.position  # float64 subtraction, then cast
    out[:, 3] = d.weight[order]
    rot = d.rotation[order]
    for k in range(3):  # the three axes: columns of R
        out[:, 4 + 4 * k:7 + 4 * k] = rot[:, :, k]
        out[:, 7 + 4 * k] = d.half_extents[order, k]
    info = out[:, 16:20].view(np.uint32)
    info[:, 0] = d.material[order]
    info[:, 1] = d.layer[order]
    info[:, 2] = order
    info[:, 3] = d.opacity[order].astype(np.float32).view(np.uint32)
    return out, order


def pack_lights(scene: Scene, tau: float) -> np.ndarray:
    li = scene.lights
    out = np.zeros((len(li), 8), dtype=np.float32)
    out[:, 0:3] = li.position - scene.camera.position
    out[:, 3] = li.radius(tau)
    out[:, 4:7] = li.color
    out[:, 7] = li.intensity
    return out


def pack_geometry(scene: Scene) -> np.ndarray:
    g = scene.geometry
    idx = g.indices.reshape(-1)
    out = np.zeros((idx.size, 8), dtype=np.float32)
    out[:, 0:3] = g.positions[idx] - scene.camera.position
    out[:, 3] = np.repeat(g.material, 3).astype(np.uint32).view(np.float32)
    out[:, 4:7] = g.normals[idx]
    return out


def frame_uniforms(scene: Scene, cfg) -> np.ndarray:
    """The frame's uniform block (shaders/include/frame.glsl); cfg: the FrameConfig."""
    cam = scene.camera
    view = np.eye(4)
    view[:3, :3] = cam.view_rotation()
    view_proj = cam.projection() @ view
    u = np.zeros(48, dtype=np.float32)
    u[0:16] = view_proj.T.reshape(-1)  # GLSL matrices are column-major
    u[16:32] = np.linalg.inv(view_proj).T.reshape(-1)
    u[32:35] = scene.sun_direction
    u[35] = scene.ambient
    u[36:39] = scene.sun_color
    u[39] = 1.0
    u[40:44].view(np.uint32)[:] = (len(scene.decals), len(scene.lights), cam.width, cam.height)
    u[44:48] = (cfg.tau, 1.0 if scene.angle_fade else 0.0, D2_CLAMP, 0.0)
    return u
