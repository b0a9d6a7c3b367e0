// Clustered lights (Olsson et al. 2012): the pixel's froxel holds the lights whose cut-off
// cube (radius r) overlaps it, in ascending index (sorted), so sums match brute force.
#include "clustered_common.glsl"

layout(std140, set = 2, binding = 0) uniform ClusterGridLights { ClusterGrid grid; } cl_light_grid;
layout(std430, set = 2, binding = 1) readonly buffer ClusterCountsLights { uint cl_light_counts[]; };
layout(std430, set = 2, binding = 2) readonly buffer ClusterListsLights { uint cl_light_lists[]; };

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    uvec2 list = cluster_list_of(cl_light_grid.grid, pix, p);
    uint count = min(cl_light_counts[list.x], cl_light_grid.grid.cap.x);
    for (uint j = 0u; j < count; ++j) {
        uint i = cl_light_lists[list.y + j];
        if (light_inside(lights[i], p)) {
            cnt.w++;
            sum += light_eval(lights[i], s, p, v);
        }
    }
    cnt.z += count;
    return sum;
}
