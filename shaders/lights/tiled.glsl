// Tiled 2.5D lights (Harada et al. 2012): the pixel's screen tile holds the lights whose cut-off
// volumes pass its side planes, depth bounds and 2.5D mask (tiled_cull.comp), in ascending index,
// so sums match brute force; light_inside is the exact cut-off test.
#include "tiled_common.glsl"

layout(std140, set = 2, binding = 0) uniform TiledGridLights { TiledGrid g; } tl_grid;
layout(std430, set = 2, binding = 1) readonly buffer TileCountsLights { uint tl_counts[]; };
layout(std430, set = 2, binding = 2) readonly buffer TileListsLights { uint tl_lists[]; };

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    uint t = tiled_tile_of(tl_grid.g, pix), cap = tl_grid.g.dims.w;
    uint count = min(tl_counts[t], cap);
    for (uint j = 0u; j < count; ++j) {
        uint i = tl_lists[t * cap + j];
        if (light_inside(lights[i], p)) {
            cnt.w++;
            sum += light_eval(lights[i], s, p, v);
        }
    }
    cnt.z += count;
    return sum;
}
