// implicit-grid lights (Ikkala et al. 2024): the candidates at p are the AND of the bitmasks of
// p's cells on the three world axes (light cut-off cubes, built by implicit_grid_build.comp),
// walked from low to high: in packed order (IGL_MAPPED 0) the sum runs in brute force's order, in
// Morton order (IGL_MAPPED 1) it equals it up to float rounding. Works at any point.
#include "bitmask_common.glsl"
#include "implicit_grid_common.glsl"

layout(std140, set = 2, binding = 0) uniform IgDimsLights { IgDims g; } igl;
layout(std430, set = 2, binding = 1) readonly buffer IgStateLights { uint igl_state[]; };
layout(std430, set = 2, binding = 2) readonly buffer IgMasksLights { uint igl_masks[]; };
#if IGL_MAPPED  // bit b is item igl_map[b] (the technique's `order` parameter)
layout(std430, set = 2, binding = 4) readonly buffer IgMapLights { uint igl_map[]; };
#define IGL_ITEM(b) igl_map[b]
#else       // bit b is packed item b
#define IGL_ITEM(b) (b)
#endif

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    if (frame.counts.y == 0u) return sum;  // nothing was built
    IgDims g = igl.g;
    uint res = g.dims.x;
    uvec3 row;
    for (uint a = 0u; a < 3u; ++a) {
        // Outside the union of the lights' cubes on any axis: no light reaches p.
        if (!(p[a] >= uintBitsToFloat(igl_state[IG_ORIGIN + a]) && p[a] <= uintBitsToFloat(igl_state[IG_TOP + a])))
            return sum;
        row[a] = a * res + grid_cell(p[a], uintBitsToFloat(igl_state[IG_ORIGIN + a]),
                                     uintBitsToFloat(igl_state[IG_SCALE + a]), res);
    }
    uint first = max(max(igl_state[IG_RANGES + 2u * row.x], igl_state[IG_RANGES + 2u * row.y]),
                     igl_state[IG_RANGES + 2u * row.z]);
    uint last = ~max(max(igl_state[IG_RANGES + 2u * row.x + 1u], igl_state[IG_RANGES + 2u * row.y + 1u]),
                     igl_state[IG_RANGES + 2u * row.z + 1u]);
    if (first > last) return sum;
    uvec3 fine = uvec3(ig_fine(g, row.x), ig_fine(g, row.y), ig_fine(g, row.z));
    uvec3 coarse = uvec3(ig_coarse(g, row.x), ig_coarse(g, row.y), ig_coarse(g, row.z));
    for (uint cw = first >> 5u; cw <= (last >> 5u); ++cw) {
        uint words = igl_masks[coarse.x + cw] & igl_masks[coarse.y + cw] & igl_masks[coarse.z + cw];
        while (words != 0u) {
            uint w = cw * 32u + uint(findLSB(words));
            words &= words - 1u;
            uint bits = igl_masks[fine.x + w] & igl_masks[fine.y + w] & igl_masks[fine.z + w];
            while (bits != 0u) {
                uint i = IGL_ITEM(w * 32u + uint(findLSB(bits)));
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
