#version 460
// deferred-decals, "counters": the shading pass overwrites counters[], so the decal draw counts
// into a buffer of its own (x: fragments = candidates, y: true overlaps); this pass, after
// shading, adds it into counters[].xy.
#include "frame.glsl"
layout(local_size_x = DEFERRED_COUNTERS_WG) in;
layout(std430, set = 1, binding = 1) readonly buffer DecalCounts { uvec2 dcount[]; };
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= frame.counts.z * frame.counts.w) return;
    counters[i].xy += dcount[i];
}
