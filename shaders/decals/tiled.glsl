// Tiled 2.5D decals (Harada et al. 2012): the pixel's screen tile holds the decals whose oriented
// boxes pass its side planes, depth bounds and 2.5D mask (tiled_cull.comp), in ascending packed
// index = (layer, weight, index) blend order; the exact oriented-box test is decal_eval's.
#include "tiled_common.glsl"

layout(std140, set = 1, binding = 0) uniform TiledGridDecals { TiledGrid g; } td_grid;
layout(std430, set = 1, binding = 1) readonly buffer TileCountsDecals { uint td_counts[]; };
layout(std430, set = 1, binding = 2) readonly buffer TileListsDecals { uint td_lists[]; };

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    uint t = tiled_tile_of(td_grid.g, pix), cap = td_grid.g.dims.w;
    uint count = min(td_counts[t], cap);
    for (uint j = 0u; j < count; ++j) {
        uint i = td_lists[t * cap + j];
        DecalSample x;
        if (decal_eval(decals[i], p, n, x)) {
            cnt.y++;
            accum_add(acc, decals[i], x);
        }
    }
    cnt.x += count;
}
