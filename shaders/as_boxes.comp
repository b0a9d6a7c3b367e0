#version 460
// The input of an acceleration-structure build, made on the GPU from the packed decal
// (ITEM_KIND 0) or light (1) array the motion pass moved (motion = "gpu"; host side:
// techniques/as_boxes.py). Three stages (STAGE):
//   0 bounds:  the items' Morton centres' bounds (atomicMin of order-preserving keys; the host
//              fills as_bounds with ~0 first);
//   1 codes:   each item's 30-bit Morton code over those bounds into as_keys (packed order), for
//              the radix sort (techniques/gpu_sort.py) whose permutation becomes as_order;
//   2 records: record j of the build input for item as_order[j] (the order of this frame's sort,
//              or, on refit frames, of the last build's): its padded AABB (LAYOUT 0, 6 floats:
//              min xyz, max xyz) or its VkAccelerationStructureInstanceKHR (LAYOUT 1, 16 words:
//              the 3x4 transform rows, customIndex = item | mask 0xFF << 24, sbt offset and flags
//              0, the unit-box BLAS's device address).
// A Morton centre is the padded box's centre (LAYOUT 0) or the decal's own centre (LAYOUT 1).
#include "frame.glsl"
#include "bitmask_common.glsl"
#include "as_boxes.glsl"

#ifndef ITEM_KIND
#define ITEM_KIND ITEM_DECAL
#endif
#ifndef LAYOUT
#define LAYOUT 0
#endif
#ifndef STAGE
#define STAGE 0
#endif

layout(local_size_x = AS_BOXES_WG) in;

// `pc` is the block's one member: its members are AsBoxParams' (generated), read as pc.<member>.
layout(push_constant) uniform AsBoxParamsBlock { AsBoxParams pc; };

layout(std430, set = 1, binding = 0) buffer AsBounds { uint as_bounds[]; };  // float_key(min), float_key(-max) xyz
layout(std430, set = 1, binding = 1) writeonly buffer AsKeys { uint as_keys[]; };
layout(std430, set = 1, binding = 2) readonly buffer AsOrder { uint as_order[]; };  // record -> packed item
layout(std430, set = 1, binding = 3) writeonly buffer AsRecords { uint as_records[]; };

void item_box(uint i, out vec3 lo, out vec3 hi) {
#if ITEM_KIND == ITEM_DECAL
    decal_box(decals[i], pc.pads.w, pc.pads.xyz, lo, hi);
#else
    light_box(lights[i], pc.pads.xyz, lo, hi);
#endif
}

vec3 morton_centre(uint i) {
#if LAYOUT == 1
    return decals[i].center.xyz;
#else
    vec3 lo, hi;
    item_box(i, lo, hi);
    return box_centre(lo, hi);
#endif
}

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= pc.params.x) return;
#if STAGE == 0
    vec3 c = morton_centre(k);
    for (int a = 0; a < 3; ++a) {
        atomicMin(as_bounds[a], float_key(c[a]));
        atomicMin(as_bounds[3 + a], float_key(-c[a]));
    }
#elif STAGE == 1
    vec3 lo = vec3(key_float(as_bounds[0]), key_float(as_bounds[1]), key_float(as_bounds[2]));
    vec3 hi = -vec3(key_float(as_bounds[3]), key_float(as_bounds[4]), key_float(as_bounds[5]));
    precise vec3 extent = hi - lo;
    as_keys[k] = morton_code(morton_centre(k), lo, morton_cells_per_unit(extent));
#else
    uint i = as_order[k];
#if LAYOUT == 0
    vec3 lo, hi;
    item_box(i, lo, hi);
    uint o = 6u * k;
    for (int a = 0; a < 3; ++a) {
        as_records[o + a] = floatBitsToUint(lo[a]);
        as_records[o + 3 + a] = floatBitsToUint(hi[a]);
    }
#else
    Decal d = decals[i];
    uint o = 16u * k;
    for (int r = 0; r < 3; ++r) {
        vec4 row = decal_transform_row(d, r);
        for (int c = 0; c < 4; ++c) as_records[o + 4 * r + c] = floatBitsToUint(row[c]);
    }
    as_records[o + 12] = (i & 0xFFFFFFu) | (0xFFu << 24);
    as_records[o + 13] = 0u;
    as_records[o + 14] = pc.params.y;
    as_records[o + 15] = pc.params.z;
#endif
#endif
}
