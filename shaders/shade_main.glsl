// The shading pass. The generated top-level source includes frame.glsl, the shared evaluation,
// then the decal and light techniques' gather functions, then this:
//   void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix);
//   vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix);
//
// Shading paths (SHADE_PATH, FrameConfig.shading): where the undecorated surface comes from.
//   SHADE_DEFERRED (0): the G-buffer (gb_* images); the decorated surface is written back (passes
//       after shading, e.g. light volumes, read it).
//   SHADE_FORWARD (1): the rasterised fragment (forward.glsl is the fragment main; this file then
//       defines no shade_pixel / compute main).
//   SHADE_VBUFFER (2): the visibility buffer (vb_id, triangle id + 1): the triangle's 3 vertices
//       are fetched and interpolated at the camera ray's intersection with its plane.
// shade_surface is the common part (decals, lights, reflections). shade_pixel (deferred,
// visibility buffer) runs as a compute dispatch (the main() below) or, with SHADE_RAYGEN 1, from
// a ray-generation shader (rt/shade_raygen.glsl): for ray-tracing-pipeline techniques, for
// reflections on devices without ray queries, or forced (FrameConfig.shading_stage).
//
// Reflections (REFLECTIONS 1, include/reflect.glsl): surfaces with roughness below
// REFL_ROUGHNESS trace up to REFL_BOUNCES reflection rays, with a ray query or (REFL_RT_PIPELINE 1,
// ray-generation pass only) with traceRayEXT. At a reflection hit the techniques'
// gathers run only where the technique can find its items at an arbitrary point
// (DECALS_AT_HITS / LIGHTS_AT_HITS, from the technique's capabilities["reflections"]); screen-space
// and froxel techniques cannot, and their hits get no decals / no point lights.
#ifndef SHADE_RAYGEN
#define SHADE_RAYGEN 0
#endif
#if defined(REFL_RT_PIPELINE) && REFL_RT_PIPELINE && !SHADE_RAYGEN
#error "REFL_RT_PIPELINE: reflection rays with traceRayEXT need the ray-generation shading pass (SHADE_RAYGEN 1)"
#endif
#ifndef SHADE_PATH
#define SHADE_PATH SHADE_DEFERRED
#endif
#ifndef REFLECTIONS
#define REFLECTIONS 0
#endif
#ifndef DECALS_AT_HITS
#define DECALS_AT_HITS 1
#endif
#ifndef LIGHTS_AT_HITS
#define LIGHTS_AT_HITS 1
#endif

#if SHADE_PATH == SHADE_VBUFFER
layout(set = 0, binding = BINDING_VB_ID, FORMAT_VB_ID) uniform readonly uimage2D vb_id;  // triangle id + 1, 0 = empty
#endif

vec3 sky_color() {
    return frame.sun_color.w * SKY_COLOR;
}

// No NaN or inf may reach an output image.
vec3 finite_color(vec3 color) {
    color = clamp(color, vec3(0.0), vec3(65504.0));
    if (any(isnan(color))) color = vec3(0.0);
    return color;
}

// Decals on a surface at p (ng: the undecorated normal, for the angle fade and as fallback).
Surface decorate(Surface s, vec3 p, vec3 ng, inout uvec4 cnt, uvec2 pix) {
    DecalAccum acc;
    accum_init(acc, s);
    gather_decals(acc, p, ng, cnt, pix);
    return accum_resolve(acc, ng);
}

// Ambient + sun + point lights of a decorated surface seen from v (unit, towards the viewer).
vec3 shade_local(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix, bool secondary) {
    vec3 color = s.albedo * frame.sun_dir.w;  // ambient
    color += brdf(s, s.normal, v, frame.sun_dir.xyz) * frame.sun_color.rgb;
    if (!secondary || LIGHTS_AT_HITS != 0) color += gather_lights(s, p, v, cnt, pix);
    return color;
}

// The triangle t's surface at barycentrics uv (of vertices 1 and 2), seen along dir (from the
// viewer): position, interpolated normal facing the viewer (as gbuffer.frag), material.
void triangle_surface(uint t, vec2 uv, vec3 dir, out vec3 p, out Surface s) {
    Vertex a = vertices[3u * t], b = vertices[3u * t + 1u], c = vertices[3u * t + 2u];
    float w = 1.0 - uv.x - uv.y;
    p = a.pos_mat.xyz * w + b.pos_mat.xyz * uv.x + c.pos_mat.xyz * uv.y;
    vec3 face = cross(b.pos_mat.xyz - a.pos_mat.xyz, c.pos_mat.xyz - a.pos_mat.xyz);
    vec3 n = safe_normal(a.normal.xyz * w + b.normal.xyz * uv.x + c.normal.xyz * uv.y,
                         safe_normal(face, vec3(0.0, 1.0, 0.0)));
    if (dot(n, dir) > 0.0) n = -n;
    Material m = materials[floatBitsToUint(a.pos_mat.w)];
    s.albedo = m.albedo_rough.rgb;
    s.normal = n;
    s.roughness = m.albedo_rough.w;
    s.metalness = m.metal.x;
}

#if REFLECTIONS
#include "reflect.glsl"
#endif

// Decals, lights and (REFLECTIONS) reflections of the undecorated surface s at p; ng its normal.
vec3 shade_surface(uvec2 pix, vec3 p, Surface s, vec3 ng, inout uvec4 cnt) {
    s = decorate(s, p, ng, cnt, pix);
#if SHADE_PATH == SHADE_DEFERRED
    // Write the decorated surface back: passes after shading (light volumes) read it.
    ivec2 ip = ivec2(pix);
    imageStore(gb_albedo, ip, vec4(s.albedo, 1.0));
    imageStore(gb_normal, ip, vec4(s.normal, 1.0));
    imageStore(gb_material, ip, vec4(s.roughness, s.metalness, 0.0, 1.0));
#endif
    vec3 v = safe_normal(-p, s.normal);  // the camera is at the origin
    vec3 color = shade_local(s, p, v, cnt, pix, false);
#if REFLECTIONS
    uint bounces;
    color = reflect_shade(color, s, p, ng, v, pix, bounces);
    imageStore(refl_mask, ivec2(pix), uvec4(bounces));
#endif
    return color;
}

#if SHADE_PATH != SHADE_FORWARD
// The camera ray through the pixel centre (camera-relative: from the origin), not normalised.
vec3 camera_ray(uvec2 pix) {
    vec2 ndc = (vec2(pix) + 0.5) / vec2(frame.counts.zw) * 2.0 - 1.0;
    vec4 q = frame.inv_view_proj * vec4(ndc, 1.0, 1.0);
    return q.xyz / q.w;
}

// The undecorated surface of the pixel; false on sky.
bool fetch_surface(uvec2 pix, out vec3 p, out Surface s, out vec3 ng) {
    ivec2 ip = ivec2(pix);
#if SHADE_PATH == SHADE_VBUFFER
    uint id = imageLoad(vb_id, ip).x;
    if (id == 0u) return false;
    uint t = id - 1u;
    // Barycentrics of the camera ray's intersection with the triangle's plane (Moller-Trumbore,
    // origin 0), clamped into the triangle (the pixel centre is inside it up to rounding).
    vec3 d = camera_ray(pix);
    vec3 a = vertices[3u * t].pos_mat.xyz;
    vec3 e1 = vertices[3u * t + 1u].pos_mat.xyz - a, e2 = vertices[3u * t + 2u].pos_mat.xyz - a;
    vec3 pv = cross(d, e2);
    float det = dot(e1, pv);
    vec2 uv = vec2(1.0 / 3.0);
    if (abs(det) > 0.0) {
        vec3 tv = -a;
        vec3 qv = cross(tv, e1);
        uv = vec2(dot(tv, pv), dot(d, qv)) / det;
        uv = clamp(uv, 0.0, 1.0);
        float sum = uv.x + uv.y;
        if (sum > 1.0) uv /= sum;
        if (any(isnan(uv))) uv = vec2(1.0 / 3.0);
    }
    triangle_surface(t, uv, d, p, s);
    ng = s.normal;
    return true;
#else
    vec4 pos = imageLoad(gb_position, ip);
    if (pos.w == 0.0) return false;
    p = pos.xyz;
    vec3 gn = imageLoad(gb_normal, ip).xyz;
    s.albedo = imageLoad(gb_albedo, ip).rgb;
    s.normal = gn;
    vec2 rm = imageLoad(gb_material, ip).xy;
    s.roughness = rm.x;
    s.metalness = rm.y;
    ng = safe_normal(gn, vec3(0, 1, 0));
    return true;
#endif
}

void shade_pixel(uvec2 pix) {
    uint w = frame.counts.z, h = frame.counts.w;
    if (pix.x >= w || pix.y >= h) return;
    ivec2 ip = ivec2(pix);
    uvec4 cnt = uvec4(0);
    vec3 color, p, ng;
    Surface s;
    if (fetch_surface(pix, p, s, ng)) {
        color = shade_surface(pix, p, s, ng, cnt);
    } else {
        color = sky_color();
#if REFLECTIONS
        imageStore(refl_mask, ip, uvec4(0u));
#endif
    }
    imageStore(out_color, ip, vec4(finite_color(color), 1.0));
#if COUNTERS
    counters[pix.y * w + pix.x] = cnt;
#endif
}

#if !SHADE_RAYGEN
layout(local_size_x = SHADE_WG, local_size_y = SHADE_WG) in;

void main() {
    shade_pixel(gl_GlobalInvocationID.xy);
}
#endif
#endif
