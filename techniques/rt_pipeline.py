"""ray-tracing-pipeline: the acceleration-structure technique (Hansen & Peters, i3D 2021 poster)
for devices with VK_KHR_ray_tracing_pipeline but no VK_KHR_ray_query (e.g. the NVIDIA H100).

The structures are exactly ray-query's (this module subclasses techniques.ray_query and reuses
its BLAS/TLAS construction: layouts "aabb" and "instances", Morton order, padding, the per-frame
"build" pass). What changes is the enumeration: the shading pass becomes a ray-generation shader
(renderer: `shading_stage = "raygen"`), and at every shading point gather_decals / gather_lights
trace one zero-length ray (origin p, tmin 0, tmax 1e-30, gl_RayFlagsNoOpaqueEXT) into the
technique's TLAS. Each technique owns one procedural hit group:
  intersection (rt/aabb_report.glsl): reports every AABB candidate at tmin;
  any-hit (rt/decals_anyhit.glsl, rt/lights_anyhit.glsl): runs once per candidate (the geometry
      has NO_DUPLICATE_ANY_HIT), counts it, runs the shared exact test and evaluation
      (decal_eval + accum_add / light_inside + light_eval) into the ray payload, then
      ignoreIntersectionEXT so traversal continues.
The renderer numbers the hit groups of the shading pipeline in plug order (decals first) and
hands each its number (FrameInputs.hit_group); the shader passes it as traceRayEXT's sbtRecordOffset (instances keep sbt
offset 0, so the TLAS is byte-for-byte ray-query's). One empty miss shader.

Decal payload: the shading point and normal, the two counters, and either the layered-wboit
DecalAccum (order independent: accumulated as candidates come) or, for `ordered`, a k-buffer of
the k topmost true hits (param `k`) that the raygen side composites after traversal, with the
same overflow statistics as ray-query.
"""
from __future__ import annotations

from . import register
from .ray_query import RayQueryDecals, RayQueryLights

_RT_EXTENSIONS = ("GL_EXT_ray_tracing",)
_REQUIRES = ("acceleration_structure", "ray_tracing_pipeline")


class _RayTracingPipeline:
    """What the ray-tracing-pipeline flavour changes of a ray-query technique (listed first in
    the bases, so these win): the name, the device features, the ray-generation shading pass."""
    name = "ray-tracing-pipeline"
    requires = _REQUIRES
    glsl_extensions = _RT_EXTENSIONS
    shading_stage = "raygen"
    shading_paths = ("deferred", "visibility-buffer")  # no traceRayEXT in fragment shaders: no forward


@register
class RtPipelineDecals(_RayTracingPipeline, RayQueryDecals):
    description = ("decal boxes in an acceleration structure, enumerated from a ray-generation shading pass "
                   "by a zero-length ray whose any-hit shader blends every candidate (Hansen & Peters 2021, "
                   "ray-tracing-pipeline flavour)")
    gather_shader = "rt/decals_gather.glsl"
    glsl_prefix = "rtd"  # rt/decals_common.glsl: rtd_accel, RtdMap, RtdStats
    hit_shaders = {"intersection": "rt/aabb_report.glsl", "any_hit": "rt/decals_anyhit.glsl"}

    def defines(self):
        return {"RTD_LAYOUT": self.LAYOUTS.index(self.p["layout"]), "RTD_K": int(self.p["k"]),
                "RTD_HIT_GROUP": int(self.frame.hit_group)}


@register
class RtPipelineLights(_RayTracingPipeline, RayQueryLights):
    description = ("light bounding cubes in an acceleration structure, enumerated from a ray-generation "
                   "shading pass by a zero-length ray whose any-hit shader lights every candidate "
                   "(Hansen & Peters 2021, ray-tracing-pipeline flavour)")
    gather_shader = "rt/lights_gather.glsl"
    glsl_prefix = "rtl"  # rt/lights_common.glsl: rtl_accel, RtlMap
    hit_shaders = {"intersection": "rt/aabb_report.glsl", "any_hit": "rt/lights_anyhit.glsl"}

    def defines(self):
        return {"RTL_PAPER_CUBE": int(bool(self.p["paper_cube"])), "RTL_HIT_GROUP": int(self.frame.hit_group)}
