#version 460
// dst[k] = src[perm[k]] for records of `words` uint32 each: applies a permutation the GPU radix
// sort (radix_*.comp) made, e.g. the Morton order of the AABBs an acceleration structure is built
// from, without the records going through the host.
#include "contract.glsl"  // GATHER_RECORDS_WG, GatherParams
layout(local_size_x = GATHER_RECORDS_WG) in;

// `pc` is the block's one member: its members are GatherParams' (generated), read as pc.<member>.
layout(push_constant) uniform GatherParamsBlock { GatherParams pc; };

layout(std430, set = 0, binding = 0) readonly buffer Permutation { uint perm[]; };
layout(std430, set = 0, binding = 1) readonly buffer Records { uint src[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Gathered { uint dst[]; };

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= pc.params.x) return;
    uint w = pc.params.y, from = perm[k] * w, to = k * w;
    for (uint j = 0u; j < w; ++j) dst[to + j] = src[from + j];
}
