"""Building scenes from command-line style parameters and running techniques on them: the
shared core of `decalbench render` and `decalbench compare` (and of the tests)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness import gpu
from harness.metrics import flip_error, image_error
from harness.scene import Scene, SceneError, load_scene, scatter_decals, scatter_lights, with_decals, with_lights


@dataclass
class SceneSpec:
    """Everything that defines a generated benchmark scene; a plain record so it is data."""
    scene: str = "floor"
    decals: int = 0
    decal_size: float = 0.5
    rotation_deg: float | None = None
    layers: int = 1
    lights: int = 0
    light_height: float = 0.1
    light_intensity: float = 0.05
    width: int = 320
    height: int = 180
    seed: int = 0


def parse_resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise SceneError(f"--resolution {text!r}: expected WIDTHxHEIGHT, e.g. 320x180") from None
    if w < 1 or h < 1 or w > 16384 or h > 16384:
        raise SceneError(f"--resolution {text!r}: width and height must be in 1..16384")
    return w, h


def parse_params(items: list[str]) -> dict:
    """KIND.TECHNIQUE.KEY=VALUE (VALUE as JSON, else a string) -> {(kind, tech): {key: value}}."""
    import json
    import re
    out: dict = {}
    for it in items or []:
        m = re.fullmatch(r"(decals|lights)\.([A-Za-z0-9_-]+)\.([A-Za-z0-9_]+)=(.*)", it)
        if not m:
            raise ValueError(f"--param {it!r}: expected KIND.TECHNIQUE.KEY=VALUE, e.g. decals.clustered.capacity=512")
        kind, tech, key, val = m.groups()
        try:
            val = json.loads(val)
        except json.JSONDecodeError:
            pass
        out.setdefault((kind, tech), {})[key] = val
    return out


def build_scene(spec: SceneSpec) -> Scene:
    for name in ("decals", "lights"):
        if getattr(spec, name) < 0:
            raise SceneError(f"--{name} {getattr(spec, name)}: must be >= 0")
    if not (np.isfinite(spec.decal_size) and spec.decal_size > 0):
        raise SceneError(f"--decal-size {spec.decal_size}: must be a positive number")
    scene = load_scene(spec.scene, seed=spec.seed, width=spec.width, height=spec.height)
    if spec.decals:
        scene = with_decals(scene, scatter_decals(scene, spec.decals, size=spec.decal_size,
                                                  rotation_deg=spec.rotation_deg, layers=spec.layers, seed=spec.seed))
    if spec.lights:
        scene = with_lights(scene, scatter_lights(scene, spec.lights, height=spec.light_height,
                                                  intensity=spec.light_intensity, seed=spec.seed))
    return scene


@dataclass
class RenderResult:
    image: np.ndarray
    times: dict[str, float]          # median ms per pass over the measured frames
    samples: list[dict[str, float]]  # every measured frame
    counters: dict[str, int]
    counter_image: np.ndarray | None = None
    config: dict = field(default_factory=dict)
    reflective_mask: np.ndarray | None = None  # pixels that traced a reflection ray


def render(ctx: gpu.Context, scene: Scene, frames: int = 5, warmup: int = 1, **cfg) -> RenderResult:
    from techniques.frame import FrameConfig, Renderer
    config = FrameConfig(**cfg)
    with Renderer(ctx, scene, config) as r:
        r.render(warmup)
        samples = r.render(max(frames, 1))
        keys = samples[0].keys()
        times = {k: float(np.median([s[k] for s in samples])) for k in keys}
        return RenderResult(r.image(), times, samples, r.counter_totals(),
                            r.counter_image() if config.counters else None, config=cfg,
                            reflective_mask=r.reflective_mask() if config.reflections else None)


def compare(ctx: gpu.Context, scene: Scene, frames: int = 3, tau: float = 5 / 256, falloff: str = "windowed",
            technique_params: dict | None = None, shading=("deferred",), reflections: bool = False) -> list[dict]:
    """Every technique that can run here against the reference: one row per technique x mode x
    shading path. References are brute force on the deferred path with the same reflections.
    technique_params: {(kind, technique): {param: value}}."""
    import techniques
    from techniques.base import BLEND_MODES, TechniqueError
    technique_params = technique_params or {}
    rows = []
    has_decals, has_lights = len(scene.decals) > 0, len(scene.lights) > 0
    common = dict(falloff=falloff, tau=tau, reflections=reflections)

    def run_row(row, cls, ref, exact, **cfg):
        if row["shading"] not in cls.shading_paths:
            return {**row, "status": f"unsupported: shading path (supports {', '.join(cls.shading_paths)})"}
        try:
            res = render(ctx, scene, frames, shading=row["shading"], **common, **cfg)
        except (gpu.UnsupportedError, TechniqueError) as exc:
            return {**row, "status": f"unsupported: {exc}"}
        return _row(row, res, ref, exact)

    # Decals: lights fixed to the reference so only the decal technique varies.
    light_ref = "brute-force" if has_lights else "none"
    if has_decals or not has_lights:
        refs = {mode: render(ctx, scene, frames, decals="brute-force", lights=light_ref, blend=mode, **common)
                for mode in BLEND_MODES}
        for cls in techniques.all_techniques():
            if cls.kind != "decals" or cls.name == "none":
                continue
            for mode in BLEND_MODES:
                if mode not in cls.blend_modes:
                    continue
                for path in shading:
                    row = {"kind": "decals", "technique": cls.name, "mode": mode, "shading": path}
                    reason = cls.why_not(ctx.info)
                    if reason:
                        rows.append({**row, "status": f"unsupported: {reason}"})
                        continue
                    rows.append(run_row(row, cls, refs[mode], refs["ordered"], decals=cls.name, lights=light_ref,
                                        blend=mode, decal_params=technique_params.get(("decals", cls.name))))
    if has_lights:
        decal_ref = "brute-force" if has_decals else "none"
        ref = render(ctx, scene, frames, decals=decal_ref, lights="brute-force", **common)
        physical = render(ctx, scene, frames, decals=decal_ref, lights="brute-force",
                          **{**common, "falloff": "physical"})
        for cls in techniques.all_techniques():
            if cls.kind != "lights" or cls.name == "none":
                continue
            for path in shading:
                row = {"kind": "lights", "technique": cls.name, "mode": falloff, "shading": path}
                reason = cls.why_not(ctx.info) or (None if falloff in cls.falloffs else "falloff not supported")
                if reason:
                    rows.append({**row, "status": f"unsupported: {reason}"})
                    continue
                rows.append(run_row(row, cls, ref, physical, decals=decal_ref, lights=cls.name,
                                    light_params=technique_params.get(("lights", cls.name))))
    return rows


def _row(row: dict, res: RenderResult, ref: RenderResult, exact: RenderResult) -> dict:
    err = image_error(res.image, ref.image)
    err_exact = image_error(res.image, exact.image)
    out = {**row, "status": "ok"}
    # The geometry pass is named by path (gbuffer, depth_prepass, vbuffer): one column for all.
    for k, v in res.times.items():
        k = k.removeprefix("frame/")
        out["ms:geometry" if k in ("gbuffer", "depth_prepass", "vbuffer") else f"ms:{k}"] = round(v, 3)
    out.update(res.counters)
    out.update({"rmse": err["rmse"], "max_abs": err["max_abs"], "psnr": err["psnr"],
                "flip": flip_error(res.image, ref.image)[0],
                "rmse_vs_exact": err_exact["rmse"], "psnr_vs_exact": err_exact["psnr"]})
    mask = ref.reflective_mask
    if mask is not None:
        refl, prim = image_error(res.image, ref.image, mask), image_error(res.image, ref.image, ~mask)
        out.update({"reflective_pixels": int(mask.sum()), "rmse_reflective": refl["rmse"],
                    "max_abs_reflective": refl["max_abs"], "rmse_primary": prim["rmse"]})
    return out
