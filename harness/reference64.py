"""A float64 CPU evaluation of the shading pass (design §3, "the reference ... against a float64
CPU evaluation on small cases").

Input is the G-buffer the GPU rasterised (read back from a render with no decals and no lights,
so the shading pass wrote the undecorated surface back unchanged); everything after the G-buffer
is recomputed here in float64 with numpy, exactly as the shared shader includes do it:

- inputs as the GPU receives them: camera-relative decal centres and light positions rounded to
  float32 (as pack_decals / pack_lights upload them; a light exactly on a float32 G-buffer surface
  must stay exactly on it), rotations, half extents, radii float32, textures RGBA8;
- decals (shaders/include/decal.glsl): centre first, then project on the unit axes and divide by
  the half extents; inside when every |l| <= 1; UV = l.xy * 0.5 + 0.5; bilinear textureLod of the
  RGBA8-quantised texture (as Context.texture_array uploads it), CLAMP_TO_EDGE, texel centres at
  (i + 0.5) / S; angle fade smoothstep(0.2, 0.5, dot(n, z)) when scene.angle_fade; the decals in
  packed (sorted) order, as harness.render.frame.pack_decals uploads them;
- blending (blend.glsl): `ordered` "over" per attribute, `layered-wboit` per layer weighted
  averages with coverage 1 - prod(1 - a), layers composited in order; safe normal with the
  geometric normal as fallback;
- BRDF (brdf.glsl), sun + ambient + sky (shade_main.glsl), lights (light.glsl) for the three
  falloffs with d^2 clamped to D2_CLAMP; the output clamped to [0, 65504], NaN -> 0.

No Python loops over pixels, decals or lights: decals and lights are processed in chunks, each
chunk fully vectorised (the ordered "over" chain is associative: a chunk composites as
acc * prod(1 - a) + sum_i x_i a_i prod_{j > i}(1 - a_j)).

Also here: `flip_error(img, ref)`, NVIDIA's FLIP (package `flip-evaluator`) on tone-mapped values.
"""
from __future__ import annotations

import numpy as np

from harness.metrics import flip_error, tonemap  # noqa: F401  (flip_error re-exported)
from harness.constants import D2_CLAMP, SKY
from harness.scene import MAX_LAYERS, Scene

CHUNK_ELEMS = 1 << 21    # pixels x decals (or lights) per vectorised chunk


# -- G-buffer ------------------------------------------------------------------------------------
def read_gbuffer(ctx, scene: Scene) -> dict[str, np.ndarray]:
    """Rasterise `scene` on the GPU and read the G-buffer back (float64 arrays, (h, w, c)).

    Rendered with decals 'none' and lights 'none': the shading pass then writes the undecorated
    surface back (albedo, safe-normalised normal, roughness/metalness) and leaves positions alone."""
    from harness.measure import read_targets
    names = ("albedo", "normal", "material", "position")
    targets = read_targets(ctx, scene, names, decals="none", lights="none", counters=False)
    alb, nrm, mat, pos = (targets[name].astype(np.float64) for name in names)
    return {"albedo": alb[..., :3], "normal": nrm[..., :3], "rough": mat[..., 0], "metal": mat[..., 1],
            "position": pos[..., :3], "geometry": pos[..., 3] != 0.0}


# -- helpers ---------------------------------------------------------------------------------------
def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _safe_normal(n, fallback):
    l2 = _dot(n, n)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = n / np.sqrt(np.where(l2 > 1e-12, l2, 1.0))
    return np.where(l2 > 1e-12, out, fallback)


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def quantize_rgba8(x: np.ndarray) -> np.ndarray:
    """What an rgba8 texel holds after Context.texture_array: floor(clip(x, 0, 1) * 255 + 0.5) / 255."""
    return np.floor(np.clip(np.asarray(x, np.float64), 0.0, 1.0) * 255.0 + 0.5) / 255.0


def decal_textures(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(albedo, normal) texture arrays (K, S, S, 4) float64 as the GPU holds them."""
    dm = scene.decal_materials
    normal_rgba = np.concatenate([dm.normal * 0.5 + 0.5, np.ones(dm.normal.shape[:-1] + (1,), np.float32)], -1)
    return quantize_rgba8(dm.albedo), quantize_rgba8(normal_rgba)


def sample_bilinear(tex: np.ndarray, layer: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """textureLod(sampler2DArray, vec3(u, v, layer), 0) with LINEAR filtering and CLAMP_TO_EDGE.
    tex (K, S, S, C) indexed [layer, row (v), column (u)]; layer/u/v broadcast together."""
    S_v, S_u = tex.shape[1], tex.shape[2]
    x = u * S_u - 0.5
    y = v * S_v - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    i0, i1 = np.clip(x0, 0, S_u - 1), np.clip(x0 + 1, 0, S_u - 1)
    j0, j1 = np.clip(y0, 0, S_v - 1), np.clip(y0 + 1, 0, S_v - 1)
    k = np.broadcast_to(layer, x.shape)
    t00, t10, t01, t11 = tex[k, j0, i0], tex[k, j0, i1], tex[k, j1, i0], tex[k, j1, i1]
    return (t00 * (1 - fx) + t10 * fx) * (1 - fy) + (t01 * (1 - fx) + t11 * fx) * fy


def brdf_eval(albedo, rough, metal, n, v, l):
    """brdf.glsl, broadcast over leading axes: albedo/n/v/l (..., 3), rough/metal (...)."""
    nl = np.maximum(_dot(n, l), 0.0)
    nv = np.maximum(_dot(n, v), 1e-4)
    h = _safe_normal(v + l, n)
    nh = np.maximum(_dot(n, h), 0.0)
    vh = np.maximum(_dot(v, h), 0.0)
    r = np.clip(rough, 0.045, 1.0)
    a2 = r ** 4
    dd = nh * nh * (a2 - 1.0) + 1.0
    D = a2 / (np.pi * dd * dd)
    k = (r + 1.0) ** 2 / 8.0
    G = 1.0 / ((nv * (1.0 - k) + k) * (nl * (1.0 - k) + k))
    m = metal[..., None]
    f0 = 0.04 * (1 - m) + albedo * m
    F = f0 + (1.0 - f0) * ((1.0 - vh) ** 5)[..., None]
    spec = (D * G)[..., None] * F / 4.0
    diff = (1.0 - F) * (1.0 - m) * albedo / np.pi
    return np.where((nl > 0)[..., None], (diff + spec) * nl[..., None], 0.0)


# -- decals -----------------------------------------------------------------------------------------
def packed_decals(scene: Scene) -> dict[str, np.ndarray]:
    """The decals in blend order (harness.render.frame.pack_decals' order), float64, camera-relative."""
    d = scene.decals
    order = d.sort_order().astype(np.int64)  # = pack_decals(scene)[1]
    dm = scene.decal_materials
    mat = d.material[order].astype(np.int64)
    return {"order": order,
            # float64 subtraction, then float32: what pack_decals uploads (the G-buffer positions
            # it is compared with are float32 too)
            "center": (d.center[order] - scene.camera.position).astype(np.float32).astype(np.float64),
            "axes": d.rotation[order].astype(np.float64),           # (N, 3, 3) columns = x, y, z
            "half": d.half_extents[order].astype(np.float64),
            "weight": d.weight[order].astype(np.float64),
            "opacity": d.opacity[order].astype(np.float64),
            "layer": np.minimum(d.layer[order].astype(np.int64), MAX_LAYERS - 1),
            "material": mat,
            "rm": np.stack([dm.roughness, dm.metalness], -1).astype(np.float64)[mat]}


def _decal_chunk(D, sl, p, ng, tex_a, tex_n, fade_on):
    """Alpha (P, n), attributes (P, n, 8) = albedo, normal, rough, metal, inside (P, n)."""
    c, R, he = D["center"][sl], D["axes"][sl], D["half"][sl]
    r = p[:, None, :] - c[None]
    loc = np.einsum("pnj,njk->pnk", r, R) / he[None]
    inside = np.all(np.abs(loc) <= 1.0, axis=-1)
    u = loc[..., 0] * 0.5 + 0.5
    v = loc[..., 1] * 0.5 + 0.5
    u = np.where(inside, u, 0.5)
    v = np.where(inside, v, 0.5)
    mat = D["material"][sl][None, :]
    a = sample_bilinear(tex_a, mat, u, v)
    tn = sample_bilinear(tex_n, mat, u, v)[..., :3] * 2.0 - 1.0
    z = R[:, :, 2]
    fade = _smoothstep(0.2, 0.5, np.einsum("pj,nj->pn", ng, z)) if fade_on else 1.0
    alpha = np.where(inside, a[..., 3] * D["opacity"][sl][None] * fade, 0.0)
    nrm = np.einsum("nji,pni->pnj", R, tn)  # x*tn.x + y*tn.y + z*tn.z
    rm = np.broadcast_to(D["rm"][sl][None], alpha.shape + (2,))
    return alpha, np.concatenate([a[..., :3], nrm, rm], -1), inside


def apply_decals(scene: Scene, surf: np.ndarray, p: np.ndarray, ng: np.ndarray, blend: str):
    """surf (P, 8) undecorated attributes -> decorated (P, 8) and true overlaps per pixel (P,)."""
    D = packed_decals(scene)
    n = len(D["order"])
    P = len(p)
    overlaps = np.zeros(P, np.int64)
    if n == 0:
        return surf, overlaps
    tex_a, tex_n = decal_textures(scene)
    fade_on = bool(scene.angle_fade)
    step = max(1, CHUNK_ELEMS // max(P, 1))
    acc = surf.copy()
    if blend == "layered-wboit":
        sx = np.zeros((MAX_LAYERS, P, 8))
        sw = np.zeros((MAX_LAYERS, P))
        st = np.ones((MAX_LAYERS, P))
    for s0 in range(0, n, step):  # chunks of decals, each vectorised
        sl = slice(s0, min(n, s0 + step))
        a, x, inside = _decal_chunk(D, sl, p, ng, tex_a, tex_n, fade_on)
        overlaps += inside.sum(1)
        if blend == "ordered":
            om = 1.0 - a
            cp = np.cumprod(om[:, ::-1], axis=1)[:, ::-1]            # prod_{j >= i}
            after = np.concatenate([cp[:, 1:], np.ones((P, 1))], 1)   # prod_{j > i}
            acc = acc * cp[:, :1] + np.einsum("pn,pnc->pc", a * after, x)
        else:
            wa = a * D["weight"][sl][None]
            lay = D["layer"][sl]
            for L in range(MAX_LAYERS):  # the 4 layers, not the decals
                m = lay == L
                if m.any():
                    sx[L] += np.einsum("pn,pnc->pc", wa[:, m], x[:, m])
                    sw[L] += wa[:, m].sum(1)
                    st[L] *= np.prod(1.0 - a[:, m], axis=1)
    if blend == "layered-wboit":
        for L in range(MAX_LAYERS):
            has = sw[L] > 0
            cov = (1.0 - st[L])[:, None]
            avg = sx[L] / np.where(has, sw[L], 1.0)[:, None]
            acc = np.where(has[:, None], acc * (1 - cov) + avg * cov, acc)
    return acc, overlaps


# -- lights -----------------------------------------------------------------------------------------
def apply_lights(scene: Scene, albedo, normal, rough, metal, p, v, falloff: str, tau: float):
    """gather_lights of the brute-force technique: sum over every light (P, 3), lights applied (P,)."""
    li = scene.lights
    P = len(p)
    out = np.zeros((P, 3))
    applied = np.zeros(P, np.int64)
    n = len(li)
    if n == 0:
        return out, applied
    pos = (li.position - scene.camera.position).astype(np.float32).astype(np.float64)  # = pack_lights
    rad = li.radius(tau).astype(np.float64)
    col = li.color.astype(np.float64) * li.intensity.astype(np.float64)[:, None]
    step = max(1, CHUNK_ELEMS // max(P, 1))
    for s0 in range(0, n, step):
        sl = slice(s0, min(n, s0 + step))
        d = pos[sl][None] - p[:, None]                   # (P, n, 3) light - p
        d2 = _dot(d, d)
        r = rad[sl][None]
        if falloff == "paper":
            inside = np.all(np.abs(d) <= r[..., None], axis=-1)
        elif falloff == "windowed":
            inside = d2 <= r * r
        else:
            inside = np.ones_like(d2, bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            l = np.where((d2 > 0)[..., None], d / np.sqrt(np.where(d2 > 0, d2, 1.0))[..., None], normal[:, None])
        f = 1.0 / np.maximum(d2, D2_CLAMP)
        if falloff == "windowed":
            q = d2 / np.maximum(r * r, 1e-30)
            w = np.clip(1.0 - q * q, 0.0, 1.0)
            f = f * w * w
        b = brdf_eval(albedo[:, None], rough[:, None], metal[:, None], normal[:, None], v[:, None], l)
        contrib = b * col[sl][None] * f[..., None]
        out += np.where(inside[..., None], contrib, 0.0).sum(1)
        applied += inside.sum(1)
    return out, applied


# -- the shading pass -------------------------------------------------------------------------------
def shade64(scene: Scene, gb: dict, blend: str = "ordered", falloff: str = "windowed",
            tau: float = 5 / 256) -> tuple[np.ndarray, np.ndarray]:
    """Float64 shading of every pixel from a G-buffer (read_gbuffer). Returns the linear image
    (h, w, 3) and the per-pixel counters (h, w, 2): decal true overlaps, lights applied."""
    h, w = gb["geometry"].shape
    geo = gb["geometry"].reshape(-1)
    idx = np.flatnonzero(geo)
    p = gb["position"].reshape(-1, 3)[idx]
    gn = gb["normal"].reshape(-1, 3)[idx]
    ng = _safe_normal(gn, np.array([0.0, 1.0, 0.0]))
    surf = np.concatenate([gb["albedo"].reshape(-1, 3)[idx], gn, gb["rough"].reshape(-1)[idx, None],
                           gb["metal"].reshape(-1)[idx, None]], 1)
    surf, overlaps = apply_decals(scene, surf, p, ng, blend)
    albedo, rough, metal = surf[:, 0:3], surf[:, 6], surf[:, 7]
    normal = _safe_normal(surf[:, 3:6], ng)
    v = _safe_normal(-p, normal)
    color = albedo * float(scene.ambient)
    sun = np.broadcast_to(np.asarray(scene.sun_direction, np.float64), p.shape)
    color = color + brdf_eval(albedo, rough, metal, normal, v, sun) * scene.sun_color.astype(np.float64)
    lc, applied = apply_lights(scene, albedo, normal, rough, metal, p, v, falloff, tau)
    color = np.nan_to_num(np.clip(color + lc, 0.0, 65504.0), nan=0.0)
    img = np.broadcast_to(np.array(SKY), (h * w, 3)).copy()
    img[idx] = color
    cnt = np.zeros((h * w, 2), np.int64)
    cnt[idx, 0], cnt[idx, 1] = overlaps, applied
    return img.reshape(h, w, 3), cnt.reshape(h, w, 2)


# -- FLIP ---------------------------------------------------------------------------------------------
def flip_available() -> bool:
    try:
        import flip_evaluator  # noqa: F401
        return True
    except ImportError:
        return False


