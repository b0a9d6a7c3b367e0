// z-binning lights (Drobot 2017): the candidates of a pixel are its screen tile's bitmask AND its
// z-bin's bitmask (light cut-off cubes, built by zbinning_build.comp), walked from low to high: in
// packed order (ZBL_MAPPED 0) the sum runs in brute force's order, in depth order (ZBL_MAPPED 1)
// it equals it up to float rounding. Screen space: no lookups at reflection hits.
#include "bitmask_common.glsl"
#include "zbinning_common.glsl"

layout(std140, set = 2, binding = 0) uniform ZbDimsLights { ZbDims g; } zbl;
layout(std430, set = 2, binding = 1) readonly buffer ZbStateLights { uint zbl_state[]; };
layout(std430, set = 2, binding = 2) readonly buffer ZbMasksLights { uint zbl_masks[]; };
#if ZBL_MAPPED  // bit b is item zbl_map[b] (the technique's `order` parameter)
layout(std430, set = 2, binding = 4) readonly buffer ZbMapLights { uint zbl_map[]; };
#define ZBL_ITEM(b) zbl_map[b]
#else       // bit b is packed item b
#define ZBL_ITEM(b) (b)
#endif

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    if (frame.counts.y == 0u) return sum;  // nothing was built
    ZbDims g = zbl.g;
    float z = dot(p, g.fwd_near.xyz);
    if (!(z >= uintBitsToFloat(zbl_state[ZB_DEPTH]) && z <= uintBitsToFloat(zbl_state[ZB_DEPTH + 1]))) return sum;
    uint tile = zb_tile_row(g, pix);
    uint bin = g.sizes.w + grid_cell(z, uintBitsToFloat(zbl_state[ZB_DEPTH]), uintBitsToFloat(zbl_state[ZB_DEPTH + 2]),
                                     g.grid.w);
    uint first = max(zbl_state[ZB_RANGES + 2u * tile], zbl_state[ZB_RANGES + 2u * bin]);
    uint last = ~max(zbl_state[ZB_RANGES + 2u * tile + 1u], zbl_state[ZB_RANGES + 2u * bin + 1u]);
    if (first > last) return sum;
    uvec2 fine = uvec2(zb_fine(g, tile), zb_fine(g, bin));
    uvec2 coarse = uvec2(zb_coarse(g, tile), zb_coarse(g, bin));
    for (uint cw = first >> 5u; cw <= (last >> 5u); ++cw) {
        uint words = zbl_masks[coarse.x + cw] & zbl_masks[coarse.y + cw];
        while (words != 0u) {
            uint w = cw * 32u + uint(findLSB(words));
            words &= words - 1u;
            uint bits = zbl_masks[fine.x + w] & zbl_masks[fine.y + w];
            while (bits != 0u) {
                uint i = ZBL_ITEM(w * 32u + uint(findLSB(bits)));
                bits &= bits - 1u;
                cnt.z++;
                if (light_inside(lights[i], p)) {
                    cnt.w++;
                    sum += light_eval(lights[i], s, p, v);
                }
            }
        }
    }
    return sum;
}
