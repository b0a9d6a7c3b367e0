// z-binning decals (Drobot 2017): the candidates of a pixel are its screen tile's bitmask AND its
// z-bin's bitmask, inside both rows' word ranges (built by zbinning_build.comp), walked from low to
// high: with bits in packed order (ZBD_MAPPED 0) decals come in (layer, weight, index) blend order,
// as brute force, so `ordered` is exact; depth-ordered bits (ZBD_MAPPED 1, Drobot's) are for
// layered-wboit only. Screen space: no lookups at reflection hits.
#include "bitmask_common.glsl"
#include "zbinning_common.glsl"

layout(std140, set = 1, binding = 0) uniform ZbDimsDecals { ZbDims g; } zbd;
layout(std430, set = 1, binding = 1) readonly buffer ZbStateDecals { uint zbd_state[]; };
layout(std430, set = 1, binding = 2) readonly buffer ZbMasksDecals { uint zbd_masks[]; };
#if ZBD_MAPPED  // bit b is item zbd_map[b] (the technique's `order` parameter)
layout(std430, set = 1, binding = 4) readonly buffer ZbMapDecals { uint zbd_map[]; };
#define ZBD_ITEM(b) zbd_map[b]
#else       // bit b is packed item b
#define ZBD_ITEM(b) (b)
#endif

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.x == 0u) return;  // nothing was built
    ZbDims g = zbd.g;
    float z = dot(p, g.fwd_near.xyz);
    // Nearer or farther than every visible decal's depth range (or no decal visible): none here.
    if (!(z >= uintBitsToFloat(zbd_state[ZB_DEPTH]) && z <= uintBitsToFloat(zbd_state[ZB_DEPTH + 1]))) return;
    uint tile = zb_tile_row(g, pix);
    uint bin = g.sizes.w + grid_cell(z, uintBitsToFloat(zbd_state[ZB_DEPTH]), uintBitsToFloat(zbd_state[ZB_DEPTH + 2]),
                                     g.grid.w);
    uint first = max(zbd_state[ZB_RANGES + 2u * tile], zbd_state[ZB_RANGES + 2u * bin]);
    uint last = ~max(zbd_state[ZB_RANGES + 2u * tile + 1u], zbd_state[ZB_RANGES + 2u * bin + 1u]);
    if (first > last) return;
    uvec2 fine = uvec2(zb_fine(g, tile), zb_fine(g, bin));
    uvec2 coarse = uvec2(zb_coarse(g, tile), zb_coarse(g, bin));
    for (uint cw = first >> 5u; cw <= (last >> 5u); ++cw) {
        uint words = zbd_masks[coarse.x + cw] & zbd_masks[coarse.y + cw];
        while (words != 0u) {
            uint w = cw * 32u + uint(findLSB(words));
            words &= words - 1u;
            uint bits = zbd_masks[fine.x + w] & zbd_masks[fine.y + w];
            while (bits != 0u) {
                uint i = ZBD_ITEM(w * 32u + uint(findLSB(bits)));
                bits &= bits - 1u;
                cnt.x++;
                DecalSample x;
                if (decal_eval(decals[i], p, n, x)) {
                    cnt.y++;
                    accum_add(acc, decals[i], x);
                }
            }
        }
    }
}
