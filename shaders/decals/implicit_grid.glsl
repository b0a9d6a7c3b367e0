// implicit-grid decals (Ikkala et al. 2024): the candidates at p are the AND of the bitmasks of
// p's cells on the three world axes (built by implicit_grid_build.comp). Set bits are walked from
// low to high: with bits in packed order (IGD_MAPPED 0) decals come in (layer, weight, index) blend
// order, as brute force, so `ordered` is exact; Morton-ordered bits (IGD_MAPPED 1) are for
// layered-wboit only. Works at any point (reflection hits too): the grid lives in camera-relative
// world space and covers every decal.
#include "bitmask_common.glsl"
#include "implicit_grid_common.glsl"

layout(std140, set = 1, binding = 0) uniform IgDimsDecals { IgDims g; } igd;
layout(std430, set = 1, binding = 1) readonly buffer IgStateDecals { uint igd_state[]; };
layout(std430, set = 1, binding = 2) readonly buffer IgMasksDecals { uint igd_masks[]; };
#if IGD_MAPPED  // bit b is item igd_map[b] (the technique's `order` parameter)
layout(std430, set = 1, binding = 4) readonly buffer IgMapDecals { uint igd_map[]; };
#define IGD_ITEM(b) igd_map[b]
#else       // bit b is packed item b
#define IGD_ITEM(b) (b)
#endif

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    if (frame.counts.x == 0u) return;  // nothing was built
    IgDims g = igd.g;
    uint res = g.dims.x;
    uvec3 row;
    for (uint a = 0u; a < 3u; ++a) {
        // Outside the union of the decals' boxes on any axis: no decal there.
        if (!(p[a] >= uintBitsToFloat(igd_state[IG_ORIGIN + a]) && p[a] <= uintBitsToFloat(igd_state[IG_TOP + a])))
            return;
        row[a] = a * res + grid_cell(p[a], uintBitsToFloat(igd_state[IG_ORIGIN + a]),
                                     uintBitsToFloat(igd_state[IG_SCALE + a]), res);
    }
    // The words that can be non-zero in all three rows: the intersection of their word ranges.
    uint first = max(max(igd_state[IG_RANGES + 2u * row.x], igd_state[IG_RANGES + 2u * row.y]),
                     igd_state[IG_RANGES + 2u * row.z]);
    uint last = ~max(max(igd_state[IG_RANGES + 2u * row.x + 1u], igd_state[IG_RANGES + 2u * row.y + 1u]),
                     igd_state[IG_RANGES + 2u * row.z + 1u]);
    if (first > last) return;
    uvec3 fine = uvec3(ig_fine(g, row.x), ig_fine(g, row.y), ig_fine(g, row.z));
    uvec3 coarse = uvec3(ig_coarse(g, row.x), ig_coarse(g, row.y), ig_coarse(g, row.z));
    for (uint cw = first >> 5u; cw <= (last >> 5u); ++cw) {
        uint words = igd_masks[coarse.x + cw] & igd_masks[coarse.y + cw] & igd_masks[coarse.z + cw];
        while (words != 0u) {
            uint w = cw * 32u + uint(findLSB(words));
            words &= words - 1u;
            uint bits = igd_masks[fine.x + w] & igd_masks[fine.y + w] & igd_masks[fine.z + w];
            while (bits != 0u) {
                uint i = IGD_ITEM(w * 32u + uint(findLSB(bits)));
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
