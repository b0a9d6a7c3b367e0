// ray-tracing-pipeline lights, ray-generation side: one zero-length ray into the lights'
// structure; the hit group RTL_HIT_GROUP (lights_anyhit.glsl) tests and lights per candidate.
#include "rt/lights_common.glsl"
layout(location = RTL_PAYLOAD_LOCATION) rayPayloadEXT RtlPayload rtl_pl;

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.y == 0u) return vec3(0.0);  // no lights: the structure is an empty placeholder
    rtl_pl.s = s;
    rtl_pl.p = p;
    rtl_pl.v = v;
    rtl_pl.sum = vec3(0.0);
    rtl_pl.cnt = uvec2(0u);
    traceRayEXT(rtl_accel, gl_RayFlagsNoOpaqueEXT, 0xFFu, RTL_HIT_GROUP, 0u, 0u,
                p, 0.0, vec3(0.0, 0.0, 1.0), 1e-30, RTL_PAYLOAD_LOCATION);
    cnt.zw += rtl_pl.cnt;
    return rtl_pl.sum;
}
