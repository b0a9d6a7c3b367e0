// software-bvh decals: the decals' padded AABBs in a linear BVH built on the GPU every frame
// (bvh_build.comp), walked at the shading point (bvh_walk.glsl); every leaf box that holds p is a
// candidate for the exact oriented-box test. layered-wboit is order independent: hits blend as
// they come. ordered: the k-buffer of the SBVH_K topmost true hits (kbuffer.glsl, as ray-query),
// composited in blend order after the walk; dropped hits are counted.
#define BVH(name) bvh_decal_##name
#define BVH_SET 1
#include "bvh_walk.glsl"
layout(std430, set = 1, binding = 4) buffer SbvhdKbStats { uint sbvhd_overflow_pixels; uint sbvhd_dropped; };
#define KBUF_K SBVH_K
#include "kbuffer.glsl"

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.x == 0u) return;  // no decals: no tree
    BVH(begin)();
    uint kb[SBVH_K];  // the k-buffer: ordered only
    uint nk = 0u, dropped = 0u;
    uint i;
    while (BVH(next)(p, i)) {
        kbuf_candidate(i, p, n, acc, cnt, kb, nk, dropped);
    }
    BVH(end)();
#if BLEND_MODE == BLEND_ORDERED
    kbuf_blend(acc, kb, nk, p, n);
    if (dropped > 0u) {
        atomicAdd(sbvhd_overflow_pixels, 1u);
        atomicAdd(sbvhd_dropped, dropped);
    }
#endif
}
#undef BVH
#undef BVH_SET
