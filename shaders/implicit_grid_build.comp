#version 460
// implicit-grid build: the three stages of the "build" pass (STAGE), for decals or lights
// (ITEM_KIND). Nothing is kept from the last frame: the host fills ig_state with ~0 and ig_masks
// and ig_stats with 0 first. Invocation b handles bit b; its item is b itself (bits in packed =
// blend order) or, with ITEM_MAPPED, ig_map[b] (bits in the order the host chose, e.g. Morton).
//   STAGE 0, bounds: every item's padded AABB; the grid's bounds (their union) by atomicMin on
//       order-preserving keys, reduced per workgroup in shared memory first (one global atomic per
//       workgroup and component instead of one per item).
//   STAGE 1, finalize: one invocation turns the keys into the grid's corners and cells per unit
//       (cubic cells, `res` of them on the longest axis), so that binning and every lookup use
//       the same float values.
//   STAGE 2, bin: each item sets its bit in every cell its interval covers on each axis; whoever
//       sets the first bit of a fine word also sets the coarse bit (unless HIERARCHY is 0) and widens
//       the row's word range.
#include "frame.glsl"
#include "bitmask_common.glsl"
#include "implicit_grid_common.glsl"

#ifndef ITEM_KIND
#define ITEM_KIND ITEM_DECAL
#endif
#ifndef STAGE
#define STAGE 0
#endif
#ifndef ITEM_MAPPED
#define ITEM_MAPPED 0
#endif
#ifndef HIERARCHY
#define HIERARCHY 1  // 0: no coarse masks (the gathers then walk every word of the range)
#endif

layout(local_size_x = BITMASK_BUILD_WG) in;

layout(std140, set = 1, binding = 0) uniform IgDimsBlock { IgDims g; } ig;
layout(std430, set = 1, binding = 1) buffer IgState { uint ig_state[]; };
layout(std430, set = 1, binding = 2) buffer IgMasks { uint ig_masks[]; };
layout(std430, set = 1, binding = 3) buffer IgStats { uint ig_stats[]; };  // binned entries (64-bit)
layout(std430, set = 1, binding = 4) readonly buffer IgMap { uint ig_map[]; };  // bit -> packed index

void item_bounds(uint b, out vec3 lo, out vec3 hi) {
#if ITEM_MAPPED
    uint i = ig_map[b];
#else
    uint i = b;
#endif
#if ITEM_KIND == ITEM_DECAL
    decal_bounds(decals[i], lo, hi);
#else
    light_bounds(lights[i], lo, hi);
#endif
}

#if STAGE == 0
shared uint wg_keys[6];

void main() {
    uint t = gl_LocalInvocationIndex;
    if (t < 6u) wg_keys[t] = 0xFFFFFFFFu;
    barrier();
    uint i = gl_GlobalInvocationID.x;
    if (i < ig.g.dims.w) {
        vec3 lo, hi;
        item_bounds(i, lo, hi);
        for (int a = 0; a < 3; ++a) {
            atomicMin(wg_keys[a], float_key(lo[a]));
            atomicMin(wg_keys[3 + a], float_key(-hi[a]));
        }
    }
    barrier();
    if (t < 6u && wg_keys[t] != 0xFFFFFFFFu) atomicMin(ig_state[IG_KEYS + t], wg_keys[t]);
}
#elif STAGE == 1
void main() {
    if (gl_GlobalInvocationID.x != 0u) return;
    vec3 lo, hi;
    for (int a = 0; a < 3; ++a) {
        lo[a] = key_float(ig_state[IG_KEYS + a]);
        hi[a] = -key_float(ig_state[IG_KEYS + 3 + a]);
    }
    // Cubic cells: `res` cells on the longest axis, the same cell size on the others. Cells much
    // thinner than the items (a floor's height split 512 ways) cull nothing more and make every
    // item set hundreds of bits.
    vec3 ext = hi - lo;
    float scale = float(ig.g.dims.x) / max(max(max(ext.x, ext.y), ext.z), 1e-30);  // padding keeps hi > lo
    for (int a = 0; a < 3; ++a) {
        ig_state[IG_ORIGIN + a] = floatBitsToUint(lo[a]);
        ig_state[IG_TOP + a] = floatBitsToUint(hi[a]);
        ig_state[IG_SCALE + a] = floatBitsToUint(scale);
    }
}
#else
shared uint wg_entries;

void main() {
    if (gl_LocalInvocationIndex == 0u) wg_entries = 0u;
    barrier();
    uint i = gl_GlobalInvocationID.x;
    IgDims g = ig.g;
    if (i < g.dims.w) {
        vec3 lo, hi;
        item_bounds(i, lo, hi);
        uint res = g.dims.x;
        uint w = i >> 5u, bit = 1u << (i & 31u);
        uint cw = w >> 5u, cbit = 1u << (w & 31u);
        uint entries = 0u;
        for (uint a = 0u; a < 3u; ++a) {
            float origin = uintBitsToFloat(ig_state[IG_ORIGIN + a]);
            float scale = uintBitsToFloat(ig_state[IG_SCALE + a]);
            uint c0 = grid_cell(lo[a], origin, scale, res), c1 = grid_cell(hi[a], origin, scale, res);
            for (uint c = c0; c <= c1; ++c) {
                uint row = a * res + c;
                if (atomicOr(ig_masks[ig_fine(g, row) + w], bit) == 0u) {
#if HIERARCHY
                    atomicOr(ig_masks[ig_coarse(g, row) + cw], cbit);
#endif
                    atomicMin(ig_state[IG_RANGES + 2u * row], w);
                    atomicMin(ig_state[IG_RANGES + 2u * row + 1u], ~w);
                }
            }
            entries += c1 - c0 + 1u;
        }
        atomicAdd(wg_entries, entries);
    }
    barrier();
    if (gl_LocalInvocationIndex == 0u) ADD_COUNT64(ig_stats[0], ig_stats[1], wg_entries);
}
#endif
