#version 460
// software-bvh's tree (techniques/software_bvh.py): one level of the implicit binary tree over the
// Morton-sorted leaves, per dispatch. Node j of a level is the union of nodes 2j and 2j + 1 of the
// level below (2j alone where the level below is odd). The union of the leaves' true padded AABBs
// (min/max: exact), so every node holds all the boxes under it, whatever the Morton order that
// placed them (the order only decides how tight the nodes are).
#include "contract.glsl"
layout(local_size_x = BVH_BUILD_WG) in;

// x: the first node of the level below, y: its node count, z: this level's first node, w: its count
layout(push_constant) uniform BvhLevel { uvec4 level; } pc;

// 6 floats a node (min xyz, max xyz); levels one after the other, the leaves first
layout(std430, set = 0, binding = 0) buffer BvhNodes { float nodes[]; };

void main() {
    uint j = gl_GlobalInvocationID.x;
    if (j >= pc.level.w) return;
    uint a = 6u * (pc.level.x + 2u * j);
    vec3 lo = vec3(nodes[a], nodes[a + 1u], nodes[a + 2u]);
    vec3 hi = vec3(nodes[a + 3u], nodes[a + 4u], nodes[a + 5u]);
    if (2u * j + 1u < pc.level.y) {
        uint b = a + 6u;
        lo = min(lo, vec3(nodes[b], nodes[b + 1u], nodes[b + 2u]));
        hi = max(hi, vec3(nodes[b + 3u], nodes[b + 4u], nodes[b + 5u]));
    }
    uint o = 6u * (pc.level.z + j);
    for (uint k = 0u; k < 3u; ++k) {
        nodes[o + k] = lo[k];
        nodes[o + 3u + k] = hi[k];
    }
}
