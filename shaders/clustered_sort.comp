#version 460
// Clustered lists in ascending item index: atomics fill the lists in an arbitrary order, but
// ordered blending (and bit-exact light sums) need the brute-force order. One invocation per
// cluster sorts its stored entries in place (insertion sort; lists are short).
#include "clustered_common.glsl"

layout(local_size_x = 64) in;

layout(std140, set = 1, binding = 0) uniform ClusterGridBlock { ClusterGrid grid; } cg;
layout(std430, set = 1, binding = 1) buffer ClusterCounts { uint cluster_counts[]; };
layout(std430, set = 1, binding = 2) buffer ClusterLists { uint cluster_lists[]; };

void main() {
    uint c = gl_GlobalInvocationID.x;
    if (c >= cg.grid.cap.y) return;
    uint cap = cg.grid.cap.x;
    uint n = min(cluster_counts[c], cap);
    uint base = c * cap;
    for (uint j = 1u; j < n; ++j) {
        uint v = cluster_lists[base + j];
        uint m = j;
        while (m > 0u && cluster_lists[base + m - 1u] > v) {
            cluster_lists[base + m] = cluster_lists[base + m - 1u];
            --m;
        }
        cluster_lists[base + m] = v;
    }
}
