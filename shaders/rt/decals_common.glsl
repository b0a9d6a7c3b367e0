// ray-tracing-pipeline decals: what the ray-generation side (decals_gather.glsl) and the hit
// group (aabb_report.glsl + decals_anyhit.glsl) share: set 1 and the payload.
// Same structures as ray-query (RTD_LAYOUT 0 "aabb": primitive -> packed index through rtd_map[];
// RTD_LAYOUT 1 "instances": instanceCustomIndex = packed index).
#ifndef RT_DECALS_COMMON_GLSL
#define RT_DECALS_COMMON_GLSL
layout(set = 1, binding = 0) uniform accelerationStructureEXT rtd_accel;
layout(std430, set = 1, binding = 1) readonly buffer RtdMap { uint rtd_map[]; };
layout(std430, set = 1, binding = 2) buffer RtdStats { uint rtd_overflow_pixels; uint rtd_dropped; };

#define RTD_PAYLOAD_LOCATION 0
// The any-hit shader runs once per AABB candidate (NO_DUPLICATE_ANY_HIT geometry): it counts,
// runs the exact test and accumulates here, then ignores the hit so traversal continues.
struct RtdPayload {
    vec3 p;          // the shading point (camera-relative), also the ray origin
    vec3 n;          // the geometric normal
    uvec2 cnt;       // candidates, true overlaps
#if BLEND_MODE == BLEND_ORDERED
    uint kb[RTD_K];  // the RTD_K topmost true hits, ascending packed index (= blend order)
    uint nk;
    uint dropped;
#else
    DecalAccum acc;  // layered-wboit sums: order independent, accumulated as hits come
#endif
};
#endif
