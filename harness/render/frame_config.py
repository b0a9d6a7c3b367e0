"""The frame configuration (FrameConfig) and the checks that decide, before anything is
allocated, whether a configuration can run on a device: values in range, the shading stage,
what reflections need, and whether each technique supports the frame's modes and stage."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness import gpu

from techniques import get
from techniques.base import TechniqueError
from harness.constants import BLEND_MODES, DEPTH_FORMATS, FALLOFFS, MOTION_PATHS, PAPER_TAU, SHADING_PATHS

SHADING_STAGES = ("auto", "compute", "raygen")
MAX_REFLECTION_BOUNCES = 8


@dataclass
class FrameConfig:
    decals: str | None = "brute-force"
    lights: str | None = "brute-force"
    blend: str = "ordered"
    falloff: str = "windowed"
    tau: float = PAPER_TAU
    counters: bool = True
    depth_format: str = "d32"
    decal_params: dict | None = None
    light_params: dict | None = None
    shading: str = "deferred"           # "deferred" | "forward" | "visibility-buffer"
    reflections: bool = False           # ray-traced reflections (ray queries, or a ray-tracing pipeline)
    reflection_roughness: float = 0.1   # surfaces with roughness below this reflect
    reflection_bounces: int = 2         # reflection rays per pixel at most
    shading_stage: str = "auto"         # "auto" | "compute" | "raygen" (deferred / visibility-buffer)
    motion: str = "host"                # moving scenes: "host" (numpy, uploaded) | "gpu" (a compute pass)


def check_frame(ctx, cfg: FrameConfig) -> tuple[dict, str]:
    """(technique classes by kind, shading stage) of a configuration that can run on `ctx`;
    TechniqueError or gpu.UnsupportedError saying what cannot and what to use instead."""
    if cfg.blend not in BLEND_MODES:
        raise TechniqueError(f"blend mode {cfg.blend!r}: must be one of {', '.join(BLEND_MODES)}")
    if cfg.falloff not in FALLOFFS:
        raise TechniqueError(f"falloff {cfg.falloff!r}: must be one of {', '.join(FALLOFFS)}")
    if not (np.isfinite(cfg.tau) and cfg.tau > 0):
        raise TechniqueError(f"tau = {cfg.tau}: must be a positive number")
    if cfg.depth_format not in DEPTH_FORMATS:
        raise TechniqueError(f"depth_format {cfg.depth_format!r}: must be one of {', '.join(DEPTH_FORMATS)}")
    if cfg.shading not in SHADING_PATHS:
        raise TechniqueError(f"shading path {cfg.shading!r}: must be one of {', '.join(SHADING_PATHS)}")
    if cfg.shading == "forward" and not ctx.info.has("fragment_stores_and_atomics"):
        raise gpu.UnsupportedError(f"shading path 'forward' cannot run on {ctx.info.name}: its fragment shader "
                                   "writes the work counters (needs fragmentStoresAndAtomics)")
    if cfg.reflections:
        rr, rb = cfg.reflection_roughness, cfg.reflection_bounces
        if isinstance(rr, bool) or not isinstance(rr, (int, float)) or not (np.isfinite(rr) and 0 < rr <= 1):
            raise TechniqueError(f"reflection_roughness = {rr!r}: must be a number in (0, 1]")
        if isinstance(rb, bool) or not isinstance(rb, (int, np.integer)) or not 1 <= rb <= MAX_REFLECTION_BOUNCES:
            raise TechniqueError(f"reflection_bounces = {rb!r}: must be an integer in [1, {MAX_REFLECTION_BOUNCES}]")
    if cfg.motion not in MOTION_PATHS:
        raise TechniqueError(f"motion {cfg.motion!r}: must be one of {', '.join(MOTION_PATHS)}")
    if cfg.shading_stage not in SHADING_STAGES:
        raise TechniqueError(f"shading_stage {cfg.shading_stage!r}: must be one of {', '.join(SHADING_STAGES)}")
    classes = {kind: get(kind, name or "none") for kind, name in (("decals", cfg.decals), ("lights", cfg.lights))}
    stage = choose_stage(ctx, cfg, classes)
    if stage == "raygen":
        reason = ctx.info.why_not("ray_tracing_pipeline")
        if reason:
            raise gpu.UnsupportedError(f"a ray-generation shading pass cannot run here: {reason}")
    if cfg.reflections:
        need = ("acceleration_structure", "ray_tracing_pipeline" if stage == "raygen" else "ray_query")
        for f in need:
            reason = ctx.info.why_not(f)
            if not reason:
                continue
            if stage == "raygen":
                msg = f"reflections cannot run here: they trace reflection rays with traceRayEXT ({reason})"
            elif f == "acceleration_structure":
                msg = f"reflections cannot run here: they trace the scene's acceleration structure ({reason})"
            elif stage == "fragment":
                msg = (f"reflections on the forward path trace reflection rays with ray queries ({reason}); "
                       "use deferred or visibility-buffer shading: there they go through a ray-tracing "
                       "pipeline's ray-generation pass")
            else:
                msg = (f"reflections in a compute shading pass trace reflection rays with ray queries ({reason}); "
                       "shading_stage 'auto' or 'raygen' traces them through a ray-tracing pipeline")
            raise gpu.UnsupportedError(msg)
    for kind, name in (("decals", cfg.decals), ("lights", cfg.lights)):
        name = name or "none"
        cls = classes[kind]
        cls.checked_params(getattr(cfg, f"{kind[:-1]}_params"))
        reason = cls.supports(cfg, ctx.info)
        if reason:
            raise (gpu.UnsupportedError if reason.device else TechniqueError)(reason)
        if (stage == "raygen" and "ray_query" in cls.requires
                and not any(c.shading_stage == "raygen" for c in classes.values())):
            why = ("shading_stage 'raygen'" if cfg.shading_stage == "raygen" else
                   "reflections without ray queries")
            raise TechniqueError(
                f"{kind} technique {name!r} enumerates with ray queries, but the shading pass is a "
                f"ray-generation shader ({why}): use its 'ray-tracing-pipeline' flavour")
    return classes, stage


def choose_stage(ctx, cfg: FrameConfig, classes: dict) -> str:
    """What the shading pass runs in: "compute", "raygen" or (forward) "fragment"."""
    rt = [f"{k} technique {c.name!r}" for k, c in classes.items() if c.shading_stage == "raygen"]
    if cfg.shading == "forward":
        if cfg.shading_stage == "raygen":
            raise TechniqueError("shading_stage 'raygen' with shading path 'forward': the forward path shades "
                                 "in a fragment shader (traceRayEXT exists only in ray-tracing stages)")
        return "fragment"  # ray-tracing-pipeline techniques are refused by their shading_paths
    if cfg.shading_stage == "compute":
        if rt:
            raise TechniqueError(f"{' and '.join(rt)} shades in a ray-generation shader: shading_stage "
                                 "'compute' cannot run it (use 'auto' or 'raygen')")
        return "compute"
    if cfg.shading_stage == "raygen" or rt:
        return "raygen"
    if cfg.reflections and not ctx.info.has("ray_query"):
        return "raygen"  # the H100: reflection rays through the ray-tracing pipeline
    return "compute"
