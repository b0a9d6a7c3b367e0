// ray-query decals (Hansen & Peters, i3D 2021 poster): the decals' boxes live in an acceleration
// structure; a zero-length ray query at the shading point enumerates every box that contains it
// (no confirm, no early exit), and the exact oriented-box test decides.
//   RQD_LAYOUT 0 "aabb": one BLAS of the decals' world AABBs (Morton-sorted); primitive index ->
//                        packed decal index through rqd_map[].
//   RQD_LAYOUT 1 "instances": one instance per decal over a shared unit box, with the decal's own
//                        transform, so traversal tests the oriented box; customIndex = packed index.
// Blending: layered-wboit is order independent, so candidates are accumulated as they come.
// ordered: a per-pixel k-buffer of the RQD_K topmost true hits, sorted by packed index (= blend
// order), composited after traversal; hits beyond RQD_K drop the lowest and are counted.
layout(set = 1, binding = 0) uniform accelerationStructureEXT rqd_accel;
layout(std430, set = 1, binding = 1) readonly buffer RqdMap { uint rqd_map[]; };
layout(std430, set = 1, binding = 2) buffer RqdStats { uint rqd_overflow_pixels; uint rqd_dropped; };

// tmax = 0 makes boxes half-open on lavapipe; any tiny positive value gives closed boxes.
#define RQD_TMAX 1e-30

#define KBUF_K RQD_K
#include "kbuffer.glsl"

uint rqd_candidate_index(rayQueryEXT rq) {
#if RQD_LAYOUT == 1
    return uint(rayQueryGetIntersectionInstanceCustomIndexEXT(rq, false));
#else
    return rqd_map[uint(rayQueryGetIntersectionPrimitiveIndexEXT(rq, false))];
#endif
}

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.x == 0u) return;  // no decals: the structure is an empty placeholder
    rayQueryEXT rq;
    rayQueryInitializeEXT(rq, rqd_accel, gl_RayFlagsNoOpaqueEXT, 0xFFu, p, 0.0, vec3(0.0, 0.0, 1.0), RQD_TMAX);
    uint kb[RQD_K];  // the k-buffer: ordered only
    uint nk = 0u, dropped = 0u;
    while (rayQueryProceedEXT(rq)) {
        if (rayQueryGetIntersectionTypeEXT(rq, false) != gl_RayQueryCandidateIntersectionAABBEXT) continue;
        uint i = rqd_candidate_index(rq);
        kbuf_candidate(i, p, n, acc, cnt, kb, nk, dropped);
    }
#if BLEND_MODE == BLEND_ORDERED
    kbuf_blend(acc, kb, nk, p, n);
    if (dropped > 0u) {
        atomicAdd(rqd_overflow_pixels, 1u);
        atomicAdd(rqd_dropped, dropped);
    }
#endif
}
