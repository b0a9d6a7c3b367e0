"""The frame configuration (FrameConfig, whose values are checked when it is made) and the
pre-flight check that decides, before anything is allocated, whether a configuration can run on
a device at a scene's size: the shading stage, what reflections need, and whether each technique supports the frame's modes,
stage and sizes (Technique.supports)."""
from __future__ import annotations

import copy
from dataclasses import dataclass

from harness import gpu

from techniques import get
from techniques.base import Refusal, SceneSize, TechniqueError
from harness.config import frame_default, frame_knobs
from harness.constants import MAX_REFLECTION_BOUNCES, SHADING_STAGES  # noqa: F401 (importers name them here)


@dataclass(frozen=True)
class FrameConfig:
    """A frame's configuration; the defaults of its declared fields come from harness.config. It is
    checked when it is made (every declared field against its declaration, the techniques' names
    and parameters against theirs), so the pre-flight, the techniques and the renderer take its
    values as they are: decal_params / light_params become the techniques' CheckedParams. It is
    immutable, so a configuration once checked stays what was checked."""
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

    def __post_init__(self):
        """Every declared field's value against its declaration (harness.config) and each kind's
        parameters against its technique's; TechniqueError naming the field or parameter and the
        value. The technique names are the registry's to check."""
        for knob in frame_knobs():
            if knob.frame not in ("decals", "lights"):
                knob.validate(getattr(self, knob.frame), f"{knob.frame} =", TechniqueError)
        for kind in ("decals", "lights"):
            key = f"{kind[:-1]}_params"
            object.__setattr__(self, key, get(kind, getattr(self, kind) or "none").checked_params(getattr(self, key)))


    def with_counters(self, on: bool) -> "FrameConfig":
        """This configuration with the counters on or off: the same checked values (a flag that
        every value admits is no reason to check them again)."""
        if self.counters == on:
            return self
        out = copy.copy(self)
        object.__setattr__(out, "counters", bool(on))
        return out


def preflight(cfg: FrameConfig, info, scene: SceneSize | None = None) -> tuple[dict, str, Refusal | None]:
    """(technique classes by kind, shading stage, why the frame cannot run or None): every
    refusal that depends only on the configuration, the scene's size and the device, decided
    before anything is allocated. A sweep records the refusal as its point's status; the
    renderer raises it (check_frame). A value out of range or an unknown technique or parameter
    is no refusal but an error, raised when the FrameConfig is made: TechniqueError."""
    classes = {kind: get(kind, name or "none") for kind, name in (("decals", cfg.decals), ("lights", cfg.lights))}
    stage, reason = choose_stage(info, cfg, classes)
    return classes, stage, reason or _frame_refusal(info, cfg, classes, stage, scene)


def _frame_refusal(info, cfg: FrameConfig, classes: dict, stage: str, scene: SceneSize | None) -> Refusal | None:
    """Why a frame of this shading stage cannot run on the device, or None (see preflight)."""
    if cfg.shading == "forward" and not info.has("fragment_stores_and_atomics"):
        return Refusal.of_device(f"shading path 'forward' cannot run on {info.name}: its fragment shader "
                                 "writes the work counters (needs fragmentStoresAndAtomics)")
    if stage == "raygen":
        reason = info.why_not("ray_tracing_pipeline")
        if reason:
            return Refusal.of_device(f"a ray-generation shading pass cannot run here: {reason}")
    if cfg.reflections:
        reason = _reflections_refusal(info, cfg, stage)
        if reason:
            return reason
    for kind, cls in classes.items():
        # a kind the scene has none of gets no technique, so nothing of its size can refuse it
        size = scene if scene is None or scene.items(kind) else None
        reason = cls.supports(cfg, info, size)
        if reason:
            return reason
        if (stage == "raygen" and "ray_query" in cls.requires
                and not any(c.shading_stage == "raygen" for c in classes.values())):
            why = ("shading_stage 'raygen'" if cfg.shading_stage == "raygen" else
                   "reflections without ray queries")
            return Refusal(f"{kind} technique {cls.name!r} enumerates with ray queries, but the shading pass is a "
                           f"ray-generation shader ({why}): use its 'ray-tracing-pipeline' flavour")
    if stage == "raygen" and any("GL_EXT_ray_query" in c.glsl_extensions for c in classes.values()):
        return Refusal(f"decals {classes['decals'].name!r} with lights {classes['lights'].name!r}: a "
                       "ray-tracing-pipeline technique cannot be mixed with a ray-query one in one shading pass; "
                       "use the same flavour for both, or a non-ray-traced technique for the other kind")
    return None


def _reflections_refusal(info, cfg: FrameConfig, stage: str) -> Refusal | None:
    """Why this device cannot trace the frame's reflection rays in this stage, or None."""
    for f in ("acceleration_structure", "ray_tracing_pipeline" if stage == "raygen" else "ray_query"):
        reason = info.why_not(f)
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
        return Refusal.of_device(msg)
    return None


def check_frame(ctx, cfg: FrameConfig, scene: SceneSize | None = None) -> tuple[dict, str]:
    """(technique classes by kind, shading stage) of a configuration that can run on `ctx`;
    TechniqueError or gpu.UnsupportedError with preflight's refusal, saying what cannot and what
    to use instead."""
    classes, stage, reason = preflight(cfg, ctx.info, scene)
    if reason:
        raise (gpu.UnsupportedError if reason.device else TechniqueError)(reason)
    return classes, stage


def choose_stage(info, cfg: FrameConfig, classes: dict) -> tuple[str, Refusal | None]:
    """What the shading pass runs in: "compute", "raygen" or (forward) "fragment"; and why that
    stage cannot shade these techniques, or None."""
    rt = [f"{k} technique {c.name!r}" for k, c in classes.items() if c.shading_stage == "raygen"]
    if cfg.shading == "forward":
        if cfg.shading_stage == "raygen":
            return "fragment", Refusal("shading_stage 'raygen' with shading path 'forward': the forward path shades "
                                       "in a fragment shader (traceRayEXT exists only in ray-tracing stages)")
        return "fragment", None  # ray-tracing-pipeline techniques are refused by their shading_paths
    if cfg.shading_stage == "compute":
        if rt:
            return "compute", Refusal(f"{' and '.join(rt)} shades in a ray-generation shader: shading_stage "
                                      "'compute' cannot run it (use 'auto' or 'raygen')")
        return "compute", None
    if cfg.shading_stage == "raygen" or rt:
        return "raygen", None
    if cfg.reflections and not info.has("ray_query"):
        return "raygen", None  # the H100: reflection rays through the ray-tracing pipeline
    return "compute", None
