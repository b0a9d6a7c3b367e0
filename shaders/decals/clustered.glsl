// Clustered decals (Olsson et al. 2012): the pixel's froxel holds the decals whose oriented
// boxes overlap it (binned by clustered_bin.comp, sorted by clustered_sort.comp), so the walk
// is in ascending packed index = (layer, weight, index) blend order, as brute force.
#include "clustered_common.glsl"

layout(std140, set = 1, binding = 0) uniform ClusterGridDecals { ClusterGrid grid; } cl_decal_grid;
layout(std430, set = 1, binding = 1) readonly buffer ClusterCountsDecals { uint cl_decal_counts[]; };
layout(std430, set = 1, binding = 2) readonly buffer ClusterListsDecals { uint cl_decal_lists[]; };

void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    uvec2 list = cluster_list_of(cl_decal_grid.grid, pix, p);
    uint count = min(cl_decal_counts[list.x], cl_decal_grid.grid.cap.x);
    for (uint j = 0u; j < count; ++j) {
        uint i = cl_decal_lists[list.y + j];
        DecalSample x;
        if (decal_eval(decals[i], p, n, x)) {
            cnt.y++;
            accum_add(acc, decals[i], x);
        }
    }
    cnt.x += count;
}
