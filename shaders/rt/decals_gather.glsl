// ray-tracing-pipeline decals, ray-generation side: gather_decals traces one zero-length ray
// (origin p, tmin 0, tmax 1e-30, no-opaque) into the decals' structure; the hit group
// RTD_HIT_GROUP (sbtRecordOffset) does the work per candidate (decals_anyhit.glsl).
#include "rt/decals_common.glsl"
layout(location = RTD_PAYLOAD_LOCATION) rayPayloadEXT RtdPayload rtd_pl;

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.x == 0u) return;  // no decals: the structure is an empty placeholder
    rtd_pl.p = p;
    rtd_pl.n = n;
    rtd_pl.cnt = uvec2(0u);
#if BLEND_MODE == BLEND_ORDERED
    rtd_pl.nk = 0u;
    rtd_pl.dropped = 0u;
#else
    rtd_pl.acc = acc;
#endif
    traceRayEXT(rtd_accel, gl_RayFlagsNoOpaqueEXT, 0xFFu, RTD_HIT_GROUP, 0u, 0u,
                p, 0.0, vec3(0.0, 0.0, 1.0), 1e-30, RTD_PAYLOAD_LOCATION);
    cnt.xy += rtd_pl.cnt;
#if BLEND_MODE == BLEND_ORDERED
    for (uint j = 0u; j < rtd_pl.nk; ++j) {
        uint i = rtd_pl.kb[j];
        DecalSample x;
        if (decal_eval(decals[i], p, n, x)) accum_add(acc, decals[i], x);
    }
    if (rtd_pl.dropped > 0u) {
        atomicAdd(rtd_overflow_pixels, 1u);
        atomicAdd(rtd_dropped, rtd_pl.dropped);
    }
#else
    acc = rtd_pl.acc;
#endif
}
