// Ray-traced reflections (FrameConfig.reflections), included by shade_main.glsl with
// REFLECTIONS 1.
//   REFL_ROUGHNESS: surfaces with (decorated) roughness below this reflect;
//   REFL_BOUNCES: at most this many reflection rays per pixel (a chain of mirrors).
// The scene's triangles live in one opaque triangle BLAS (harness/gpu/accel_triangles.py) whose
// primitive index t is the vertices[] triangle 3t..3t+2, so the hit is fetched and interpolated
// exactly like the visibility-buffer path (triangle_surface), at the hit's barycentrics.
// At a hit the point is decorated and lit by the SAME techniques where they can work at any point
// (DECALS_AT_HITS / LIGHTS_AT_HITS); a miss returns the constant sky.
//
// Only the closest-hit query (trace_scene) has two implementations, selected by REFL_RT_PIPELINE:
//   0: GL_EXT_ray_query (compute or fragment shading pass);
//   1: GL_EXT_ray_tracing, traceRayEXT from the ray-generation shading pass (devices without ray
//      queries, e.g. the H100, or ray-tracing-pipeline techniques): the scene's triangle hit group
//      REFL_HIT_GROUP (sbtRecordOffset, stride 0; the TLAS instance has sbt offset 0) has the
//      closest-hit shader rt/reflect_hit.rchit, miss index REFL_MISS is rt/reflect_miss.rmiss.
// Everything else (coefficients, offsets, the bounce chain, shading at the hit) is shared.
#ifndef REFLECT_GLSL
#define REFLECT_GLSL

layout(set = 0, binding = BINDING_REFL_MASK, FORMAT_REFL_MASK) uniform writeonly uimage2D refl_mask;  // reflection rays traced
layout(set = 0, binding = BINDING_SCENE_ACCEL) uniform accelerationStructureEXT scene_accel;

#ifndef REFL_ROUGHNESS
#define REFL_ROUGHNESS 0.1
#endif
#ifndef REFL_BOUNCES
#define REFL_BOUNCES 2
#endif
#ifndef REFL_RT_PIPELINE
#define REFL_RT_PIPELINE 0
#endif
#define REFL_TMAX 1e20

// The reflected fraction: Schlick's Fresnel at N.V (f0 = 0.04 for dielectrics, the albedo for
// metals), faded linearly to 0 at the roughness threshold so that the image is continuous where
// a decal blends the roughness across the threshold. Every component is in [0, 1] (the mix below
// is a convex combination; no negative coefficient).
vec3 reflect_coefficient(Surface s, vec3 v) {
    if (!(s.roughness < float(REFL_ROUGHNESS))) return vec3(0.0);
    vec3 f0 = mix(vec3(0.04), s.albedo, clamp(s.metalness, 0.0, 1.0));
    float nv = clamp(dot(s.normal, v), 0.0, 1.0);
    vec3 F = f0 + (1.0 - f0) * pow(1.0 - nv, 5.0);
    float fade = clamp(1.0 - max(s.roughness, 0.0) / float(REFL_ROUGHNESS), 0.0, 1.0);
    return clamp(F * fade, 0.0, 1.0);
}

// Offset of a ray origin along the normal. Positions are camera-relative, so their float32 error
// is a few ULPs of max|p| (vertices rounded once on the host, then interpolated) and does not
// depend on where the camera is in the world. 128 ULPs (2^-16 relative) of max|p| is a safe
// margin over that error, and 1e-5 scene units keep it non-zero next to the camera.
float ray_offset(vec3 p) {
    vec3 a = abs(p);
    return max(max(a.x, a.y), a.z) * (1.0 / 65536.0) + 1e-5;
}

// Closest opaque triangle along the ray; false on a miss.
#if REFL_RT_PIPELINE
#include "rt/reflect_common.glsl"
#ifndef REFL_HIT_GROUP
#define REFL_HIT_GROUP 0
#endif
layout(location = REFL_PAYLOAD_LOCATION) rayPayloadEXT ReflPayload refl_pl;

bool trace_scene(vec3 o, vec3 d, out uint prim, out vec2 bary) {
    refl_pl.hit = 0u;
    refl_pl.prim = 0u;
    refl_pl.bary = vec2(0.0);
    traceRayEXT(scene_accel, gl_RayFlagsOpaqueEXT, 0xFFu, REFL_HIT_GROUP, 0u, REFL_MISS,
                o, 0.0, d, REFL_TMAX, REFL_PAYLOAD_LOCATION);
    prim = refl_pl.hit != 0u ? refl_pl.prim : 0u;
    bary = refl_pl.hit != 0u ? refl_pl.bary : vec2(0.0);
    return refl_pl.hit != 0u;
}
#else
bool trace_scene(vec3 o, vec3 d, out uint prim, out vec2 bary) {
    rayQueryEXT rq;
    rayQueryInitializeEXT(rq, scene_accel, gl_RayFlagsOpaqueEXT, 0xFFu, o, 0.0, d, REFL_TMAX);
    while (rayQueryProceedEXT(rq)) {}
    prim = 0u;
    bary = vec2(0.0);
    if (rayQueryGetIntersectionTypeEXT(rq, true) != gl_RayQueryCommittedIntersectionTriangleEXT) return false;
    prim = uint(rayQueryGetIntersectionPrimitiveIndexEXT(rq, true));
    bary = rayQueryGetIntersectionBarycentricsEXT(rq, true);
    return true;
}
#endif

// color = sum over the chain of (prod k) (1 - k_i) local_i, ending in the last local colour (or
// the sky on a miss). `local` is the primary surface's shaded colour; bounces = rays traced.
vec3 reflect_shade(vec3 local, Surface s, vec3 p, vec3 ng, vec3 v, uvec2 pix, out uint bounces) {
    vec3 result = vec3(0.0), weight = vec3(1.0);
    bounces = 0u;
    for (int b = 0; b < REFL_BOUNCES; ++b) {
        vec3 k = reflect_coefficient(s, v);
        if (max(max(k.x, k.y), k.z) <= 0.0) break;
        vec3 r = reflect(-v, s.normal);
        // A decal's normal map can tilt the mirror so far that r enters the surface: use the
        // undecorated normal then.
        if (dot(r, ng) <= 1e-4) r = reflect(-v, ng);
        r = safe_normal(r, ng);
        result += weight * (1.0 - k) * local;
        weight *= k;
        ++bounces;
        uint t;
        vec2 uv;
        if (!trace_scene(p + ng * ray_offset(p), r, t, uv)) {
            local = sky_color();
            break;
        }
        triangle_surface(t, uv, r, p, s);
        ng = s.normal;
        uvec4 c2 = uvec4(0u);  // secondary work is not counted: counters[] describe primary shading
#if DECALS_AT_HITS
        s = decorate(s, p, ng, c2, pix);
#endif
        v = -r;
        local = shade_local(s, p, v, c2, pix, true);
    }
    return result + weight * local;
}
#endif
