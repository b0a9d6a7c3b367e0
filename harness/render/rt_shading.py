"""The shading pass as a ray-generation shader: the ray-tracing pipeline the renderer builds when
its shading stage is "raygen" (harness/render/frame.py says when), with the hit shaders of the
ray-tracing-pipeline techniques and, with reflections, the scene's reflection rays. The shading
itself is the compute pass's shade_pixel (shaders/rt/shade_raygen.glsl).

The numbering, which the shaders pass to traceRayEXT (sbtRecordOffset, missIndex; every TLAS
instance keeps sbt offset 0 and the hit records are selected with stride 0):
  hit group i < n  the i-th ray-tracing-pipeline technique in plug order (decals before lights):
                   a procedural (AABB) group of its intersection / any-hit / closest-hit stages;
                   the technique learns its i from FrameInputs.hit_group (`hit_groups`)
  hit group n      with reflections: the scene's triangle group (closest hit rt/reflect_hit.rchit),
                   after every technique's; the shading source gets it as REFL_HIT_GROUP
  miss 0           rt/miss.rmiss: the techniques' zero-length rays
  miss 1           with reflections: rt/reflect_miss.rmiss (REFL_MISS_INDEX, contract.glsl's REFL_MISS)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from harness import gpu

REFL_MISS_INDEX = 1  # miss shader of reflection rays


def hit_groups(classes: dict[str, type]) -> dict[str, int]:
    """kind -> hit group of each technique class that shades from the ray-generation stage."""
    raygen = [kind for kind, cls in classes.items() if cls.shading_stage == "raygen"]
    return {kind: i for i, kind in enumerate(raygen)}


def reflection_defines(groups: dict[str, int]) -> dict:
    """The reflection rays' hit group, given the techniques' `hit_groups` (their miss index is
    fixed: contract.glsl has it)."""
    return {"REFL_HIT_GROUP": len(groups)}


@dataclass
class RaygenStages:
    """The compiled stages of the shading pipeline, numbered as the module docstring says."""
    raygen: bytes
    miss: list[bytes]
    groups: list  # rt_pipeline.HitGroup
    name: str
    modules: dict[str, bytes]  # label -> SPIR-V of every stage: what the techniques' sets are laid out from

    def pipeline(self, ctx, layouts: list):
        """The ray-tracing pipeline of these stages (the caller owns it)."""
        from harness.gpu.rt_pipeline import RayTracingPipeline
        return RayTracingPipeline(ctx, self.raygen, self.miss, self.groups, layouts, name=self.name)


def raygen_stages(techniques: dict, defs: dict, extensions: list[str], reflections: bool, name: str,
                  source: Callable[..., str]) -> RaygenStages:
    """The shading pipeline's stages: raygen, miss and hit groups numbered as the module docstring
    says. techniques: kind -> Technique (those with a hit group bring their hit shaders); defs,
    extensions: the shading pass's; source(defs, extensions, gather=True, tail="") -> GLSL,
    the shading source with (or, for hit shaders, without) the techniques' gather functions."""
    # the pre-flight check (frame_config.preflight) refuses a ray-query technique in this pass
    assert "GL_EXT_ray_query" not in extensions, extensions
    from harness.gpu.rt_pipeline import HitGroup
    defs = dict(defs, SHADE_RAYGEN=1)
    exts = list(dict.fromkeys(["GL_EXT_ray_tracing", *extensions]))
    raygen = gpu.compile_source(source(defs, exts, tail='#include "rt/shade_raygen.glsl"\n'), "rgen", name)
    modules = {name: raygen}
    numbered = sorted((t for t in techniques.values() if t.frame.hit_group is not None),
                      key=lambda t: t.frame.hit_group)
    assert [t.frame.hit_group for t in numbered] == list(range(len(numbered)))
    groups = []
    for t in numbered:
        stages = {}
        for stage, glsl in (("rint", "intersection"), ("rahit", "any_hit"), ("rchit", "closest_hit")):
            if t.hit_shaders.get(glsl):
                src = source(defs, exts, gather=False, tail=f'#include "{t.hit_shaders[glsl]}"\n')
                label = f"{name}-{t.kind}-{glsl}"
                stages[glsl] = modules[label] = gpu.compile_source(src, stage, label)
        groups.append(HitGroup(**stages))
    miss = [gpu.compile_file("rt/miss.rmiss")]
    if reflections:
        assert len(miss) == REFL_MISS_INDEX and defs["REFL_HIT_GROUP"] == len(groups)
        groups.append(HitGroup(closest_hit=gpu.compile_file("rt/reflect_hit.rchit"), triangles=True))
        miss.append(gpu.compile_file("rt/reflect_miss.rmiss"))
    modules.update({"rt/miss.rmiss": miss[0]}, **({"rt/reflect_hit.rchit": groups[-1].closest_hit,
                                                    "rt/reflect_miss.rmiss": miss[1]} if reflections else {}))
    return RaygenStages(raygen, miss, groups, name, modules)
