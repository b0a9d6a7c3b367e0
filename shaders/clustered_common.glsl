// Clustered shading (Olsson et al. 2012): the froxel grid shared by the binning pass
// (clustered_bin.comp), the list sort (clustered_sort.comp) and the decal and light gathers.
// Screen tiles of `tile` pixels times exponential depth slices between near and far:
// slice k spans near * (far/near)^(k/S) .. near * (far/near)^((k+1)/S).
// Cluster c = (k * tiles_y + ty) * tiles_x + tx; its list is lists[c * capacity ..], its
// count counts[c] keeps counting past capacity (overflow is read back, never silent).
#ifndef CLUSTERED_COMMON_GLSL
#define CLUSTERED_COMMON_GLSL

#include "contract.glsl"  // ClusterGrid, the grid's uniforms

// Depth slice of a view depth, clamped to [0, S-1] (depths below near go to slice 0).
int cluster_slice(ClusterGrid g, float z) {
    float s = (log(max(z, 1e-30)) - g.slicing.z) * g.slicing.y;
    return clamp(int(floor(s)), 0, int(g.dims.z) - 1);
}

// The cluster a shaded point belongs to: its pixel's tile and the slice of its view depth.
uint cluster_of(ClusterGrid g, uvec2 pix, vec3 p) {
    uvec2 t = min(pix / g.dims.w, g.dims.xy - 1u);
    uint k = uint(cluster_slice(g, dot(p, g.fwd_near.xyz)));
    return (k * g.dims.y + t.y) * g.dims.x + t.x;
}

// The point's list: x its cluster, y the index of the list's first entry (cluster * capacity).
uvec2 cluster_list_of(ClusterGrid g, uvec2 pix, vec3 p) {
    uint c = cluster_of(g, pix, p);
    return uvec2(c, c * g.cap.x);
}
#endif
