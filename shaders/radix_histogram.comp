#version 460
// Radix sort, step 1 of 3 (see radix_sort_common.glsl): the digit counts of one tile.
#include "radix_sort_common.glsl"

shared uint counts[RADIX];

void main() {
    uint t = gl_LocalInvocationID.x, tile = gl_WorkGroupID.x, i = gl_GlobalInvocationID.x;
    if (t < RADIX) counts[t] = 0u;
    barrier();
    if (i < pc.params.y) atomicAdd(counts[digit_of(keys_in[i])], 1u);
    barrier();
    // digit-major: the scan then gives every (digit, tile) its place in the output
    if (t < RADIX) hist[t * pc.params.z + tile] = counts[t];
}
