#version 460
// Clustered lists in ascending item index: atomics fill the lists in an arbitrary order, but
// ordered blending (and bit-exact light sums) need the brute-force order. Two variants of
// this file run in the "sort" pass, on disjoint sets of clusters:
//   SORT_LARGE 0: one invocation per cluster; an in-place insertion sort of the lists with at
//                 most small_max = grid.cap.z entries (short lists; no barriers).
//   SORT_LARGE 1: one workgroup per cluster; a bitonic sort in shared memory of the lists
//                 with more than small_max entries (at most SORT_N = 4096 entries = 16 KiB,
//                 the guaranteed shared memory; the host only uses it when capacity <= 4096).
// Both read capacity and small_max from the grid uniforms, so one SPIR-V module per variant
// serves every capacity (the SPIR-V cache carried to machines without glslang stays small).
#include "clustered_common.glsl"

#ifndef SORT_LARGE
#define SORT_LARGE 0
#endif
#define SORT_N CLUSTERED_SORT_N
#define SORT_WG CLUSTERED_SORT_WG
layout(local_size_x = SORT_WG) in;

layout(std140, set = 1, binding = 0) uniform ClusterGridBlock { ClusterGrid grid; } cg;
layout(std430, set = 1, binding = 1) buffer ClusterCounts { uint cluster_counts[]; };
layout(std430, set = 1, binding = 2) buffer ClusterLists { uint cluster_lists[]; };

#if SORT_LARGE
shared uint keys[SORT_N];

void main() {
    // 2D dispatch: there can be more than 65535 clusters
    uint c = gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x;
    if (c >= cg.grid.cap.y) return;                // uniform per workgroup
    uint cap = cg.grid.cap.x;
    uint n = min(cluster_counts[c], cap);
    if (n <= cg.grid.cap.z) return;                    // uniform: the small variant sorts it
    uint base = c * cap;
    uint tid = gl_LocalInvocationID.x;
    uint m = 2u;
    while (m < n) m <<= 1;
    for (uint i = tid; i < m; i += SORT_WG) keys[i] = i < n ? cluster_lists[base + i] : 0xFFFFFFFFu;
    barrier();
    for (uint k = 2u; k <= m; k <<= 1) {
        for (uint j = k >> 1; j > 0u; j >>= 1) {
            for (uint i = tid; i < m; i += SORT_WG) {
                uint l = i ^ j;
                if (l > i) {
                    uint a = keys[i], b = keys[l];
                    if ((a > b) == ((i & k) == 0u)) { keys[i] = b; keys[l] = a; }
                }
            }
            barrier();
        }
    }
    for (uint i = tid; i < n; i += SORT_WG) cluster_lists[base + i] = keys[i];
}
#else
void main() {
    uint c = gl_GlobalInvocationID.x;
    if (c >= cg.grid.cap.y) return;
    uint cap = cg.grid.cap.x;
    uint n = min(cluster_counts[c], cap);
    if (n > cg.grid.cap.z) return;                      // the large variant sorts it
    uint base = c * cap;
    for (uint j = 1u; j < n; ++j) {
        uint v = cluster_lists[base + j];
        uint q = j;
        while (q > 0u && cluster_lists[base + q - 1u] > v) {
            cluster_lists[base + q] = cluster_lists[base + q - 1u];
            --q;
        }
        cluster_lists[base + q] = v;
    }
}
#endif
