"""Procedural decal textures: the coverage, colour and normal maps of the four built-in decal
materials (splat, ring, stripes, crack) and the noise and height-field helpers they are made of."""

from __future__ import annotations

import math

import numpy as np

from .vectors import normalize


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _value_noise(S: int, cells: int, rng: np.random.Generator) -> np.ndarray:
    """(S,S) smooth value noise in [0,1], bilinear-smoothstep interpolated lattice."""
    lat = rng.random((cells + 1, cells + 1))
    t = (np.arange(S) + 0.5) / S * cells
    i0 = np.minimum(t.astype(int), cells - 1)
    f = t - i0
    f = f * f * (3 - 2 * f)
    a = lat[i0][:, i0]
    b = lat[i0][:, i0 + 1]
    c = lat[i0 + 1][:, i0]
    d = lat[i0 + 1][:, i0 + 1]
    fy = f[:, None]
    fx = f[None, :]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def _height_to_normal(h: np.ndarray, strength: float) -> np.ndarray:
    """(S,S) height in texel units * strength -> (S,S,3) unit tangent-space normals."""
    S = h.shape[0]
    dv, du = np.gradient(h * S)  # axis 0 = v (rows), axis 1 = u (cols)
    n = np.stack([-strength * du, -strength * dv, np.ones_like(h)], axis=-1)
    return normalize(n)


def default_decal_textures(S: int) -> tuple[np.ndarray, np.ndarray]:
    """(4,S,S,4) float32 rgba albedo (alpha = coverage) and (4,S,S,3) float32 unit tangent-space
    normals of splat, ring, stripes and crack; a fixed seed makes them the same on every call."""
    rng = np.random.default_rng(12345)
    c = (np.arange(S) + 0.5) / S * 2.0 - 1.0
    u = c[None, :]  # columns
    v = c[:, None]  # rows
    u, v = np.broadcast_arrays(u, v)
    r = np.hypot(u, v)
    th = np.arctan2(v, u)
    # border fade: outermost texel ring is exactly 0, ramps to 1 over ~12 % of the size
    edge = np.minimum(1.0 - np.abs(u), 1.0 - np.abs(v))
    fade = np.clip((edge - 1.5 / S) / 0.12, 0.0, 1.0)
    ones = np.ones_like(u)

    # 0: paint splat (soft disc with a wobbly rim)
    rim = 0.62 + 0.08 * np.sin(5 * th) + 0.04 * np.sin(11 * th + 1.3)
    a0 = 1.0 - _smoothstep(rim - 0.12, rim + 0.05, r)
    col0 = np.stack([0.75 * ones, 0.12 * ones, 0.10 * ones], -1)
    n0 = _height_to_normal(0.04 * a0, 1.0)

    # 1: ring
    a1 = np.exp(-(((r - 0.6) / 0.09) ** 2))
    col1 = np.stack([0.95 * ones, 0.80 * ones, 0.15 * ones], -1)
    n1 = _height_to_normal(0.03 * a1, 1.0)

    # 2: diagonal hazard stripes inside a square
    s = np.sin((u + v) * math.pi * 3.0)
    a2 = 0.5 + 0.5 * np.tanh(6.0 * s)
    col2 = np.stack([0.95 * ones, 0.95 * ones, 0.92 * ones], -1)
    n2 = _height_to_normal(0.01 * a2, 1.0)

    # 3: cracks + mottled grime, bumpy normals
    nz = 0.6 * _value_noise(S, 6, rng) + 0.4 * _value_noise(S, 13, rng)
    crack = np.exp(-((np.abs(nz - 0.5) / 0.035) ** 2))
    grime = 0.35 * _value_noise(S, 9, rng)
    a3 = np.clip(np.maximum(crack, grime) * (1.0 - _smoothstep(0.7, 1.0, r)), 0, 1)
    col3 = np.stack([0.10 * ones, 0.09 * ones, 0.08 * ones], -1)
    n3 = _height_to_normal(0.08 * (nz - crack * 0.5), 1.0)

    alphas = np.stack([a0, a1, a2, a3]) * fade[None]
    cols = np.stack([col0, col1, col2, col3])
    albedo = np.concatenate([cols, alphas[..., None]], axis=-1)
    normal = np.stack([n0, n1, n2, n3])
    return np.clip(albedo, 0.0, 1.0).astype(np.float32), normalize(normal).astype(np.float32)
