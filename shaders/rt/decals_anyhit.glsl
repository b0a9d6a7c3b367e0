// ray-tracing-pipeline decals, any-hit: one invocation per AABB candidate. Counts it, runs the
// exact test (the shared decal_eval / decal_inside) and accumulates into the payload, then
// ignores the intersection so traversal goes on to every other box containing the point.
#include "rt/decals_common.glsl"
layout(location = RTD_PAYLOAD_LOCATION) rayPayloadInEXT RtdPayload rtd_pl;

void main() {
#if RTD_LAYOUT == 1
    uint i = uint(gl_InstanceCustomIndexEXT);
#else
    uint i = rtd_map[uint(gl_PrimitiveID)];
#endif
    rtd_pl.cnt.x++;
#if BLEND_MODE == BLEND_ORDERED
    if (decal_inside(decals[i], rtd_pl.p)) {
        rtd_pl.cnt.y++;
        if (rtd_pl.nk < uint(RTD_K)) {  // insert, ascending
            uint j = rtd_pl.nk++;
            while (j > 0u && rtd_pl.kb[j - 1u] > i) { rtd_pl.kb[j] = rtd_pl.kb[j - 1u]; --j; }
            rtd_pl.kb[j] = i;
        } else {                       // full: keep the RTD_K topmost (largest index) hits
            ++rtd_pl.dropped;
            if (i > rtd_pl.kb[0]) {
                uint j = 0u;
                while (j + 1u < uint(RTD_K) && rtd_pl.kb[j + 1u] < i) { rtd_pl.kb[j] = rtd_pl.kb[j + 1u]; ++j; }
                rtd_pl.kb[j] = i;
            }
        }
    }
#else
    DecalSample x;
    if (decal_eval(decals[i], rtd_pl.p, rtd_pl.n, x)) {
        rtd_pl.cnt.y++;
        accum_add(rtd_pl.acc, decals[i], x);
    }
#endif
    ignoreIntersectionEXT;
}
