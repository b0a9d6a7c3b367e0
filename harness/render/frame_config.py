"""The frame configuration (FrameConfig) and the checks that decide, before anything is
allocated, whether a configuration can run on a device: values in range, the shading stage,
what reflections need, and whether each technique supports the frame's modes and stage."""
from __future__ import annotations

from dataclasses import dataclass

from harness import gpu

from techniques import get
from techniques.base import TechniqueError
from harness.config import frame_default, frame_knobs
from harness.constants import MAX_REFLECTION_BOUNCES, SHADING_STAGES  # noqa: F401 (importers name them here)


@dataclass
class FrameConfig:
    """A frame's configuration; the defaults of its declared fields come from harness.config."""
    decals: str | None = frame_default("decals")
    lights: str | None = frame_default("lights")
    blend: str = frame_default("blend")
    falloff: str = frame_default("falloff")
    tau: float = frame_default("tau")
    counters: bool = True
    depth_format: str = frame_default("depth_format")
    decal_params: dict | None = None
    light_params: dict | None = None
    shading: str = frame_default("shading")                # SHADING_PATHS
    reflections: bool = False           # ray-traced reflections (ray queries, or a ray-tracing pipeline)
    reflection_roughness: float = frame_default("reflection_roughness")  # surfaces below this roughness reflect
    reflection_bounces: int = frame_default("reflection_bounces")        # reflection rays per pixel at most
    shading_stage: str = frame_default("shading_stage")    # SHADING_STAGES (deferred / visibility-buffer)
    motion: str = frame_default("motion")                  # moving scenes: MOTION_PATHS


def check_values(cfg: FrameConfig) -> None:
    """Every declared field's value against its declaration (harness.config); TechniqueError
    naming the field and the value. The technique names are the registry's to check."""
    for knob in frame_knobs():
        if knob.frame not in ("decals", "lights"):
            knob.validate(getattr(cfg, knob.frame), f"{knob.frame} =", TechniqueError)


def check_frame(ctx, cfg: FrameConfig) -> tuple[dict, str]:
    """(technique classes by kind, shading stage) of a configuration that can run on `ctx`;
    TechniqueError or gpu.UnsupportedError saying what cannot and what to use instead."""
    check_values(cfg)
    if cfg.shading == "forward" and not ctx.info.has("fragment_stores_and_atomics"):
        raise gpu.UnsupportedError(f"shading path 'forward' cannot run on {ctx.info.name}: its fragment shader "
                                   "writes the work counters (needs fragmentStoresAndAtomics)")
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
