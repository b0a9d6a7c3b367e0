#version 460
// z-binning build: the three stages of the "build" pass (STAGE), for decals or lights
// (ITEM_KIND). The host fills zb_state with ~0 and zb_masks and zb_stats with 0 first.
// Invocation b handles bit b; its item is b itself (bits in packed = blend order) or, with
// ITEM_MAPPED, zb_map[b] (bits in view-depth order: Drobot's sort).
// An item's footprint: its 8 corners (decal oriented box; light cube of half-size r, which holds
// the paper's cube and the windowed sphere) projected with frame.view_proj give its screen
// rectangle, widened by a pixel (conservative under rounding), and its view-depth range, widened
// by 1e-3 relative and clamped to [near, far]. A box with a corner in front of the near plane
// gets the whole screen; a box wholly in front of near, behind far or off screen is seen by no
// pixel and is not binned (as clustered_bin.comp).
//   STAGE 0, bounds: the depth range of the visible items (atomicMin on order-preserving keys,
//       per workgroup in shared memory first).
//   STAGE 1, finalize: one invocation turns it into the bins' start, end and bins per unit, so
//       that binning and every lookup use the same float values.
//   STAGE 2, bin: each visible item sets its bit in every tile of its rectangle and every bin of
//       its depth range; whoever sets the first bit of a fine word sets the coarse bit and widens
//       the row's word range.
#include "frame.glsl"
#include "bitmask_common.glsl"
#include "zbinning_common.glsl"

#ifndef ITEM_KIND
#define ITEM_KIND ITEM_DECAL
#endif
#ifndef STAGE
#define STAGE 0
#endif
#ifndef ITEM_MAPPED
#define ITEM_MAPPED 0
#endif

layout(local_size_x = BITMASK_BUILD_WG) in;

layout(std140, set = 1, binding = 0) uniform ZbDimsBlock { ZbDims g; } zb;
layout(std430, set = 1, binding = 1) buffer ZbState { uint zb_state[]; };
layout(std430, set = 1, binding = 2) buffer ZbMasks { uint zb_masks[]; };
layout(std430, set = 1, binding = 3) buffer ZbStats { uint zb_stats[]; };  // tile, bin entries (64-bit)
layout(std430, set = 1, binding = 4) readonly buffer ZbMap { uint zb_map[]; };  // bit -> packed index

const float PIXEL_MARGIN = 1.0;     // pixels
const float DEPTH_MARGIN = 1e-3;    // relative

bool item_footprint(uint b, ZbDims g, out uvec2 t0, out uvec2 t1, out float zmin, out float zmax) {
#if ITEM_MAPPED
    uint i = zb_map[b];
#else
    uint i = b;
#endif
#if ITEM_KIND == ITEM_DECAL
    Decal d = decals[i];
    vec3 ax = d.x.xyz * d.x.w, ay = d.y.xyz * d.y.w, az = d.z.xyz * d.z.w;
    vec3 o = d.center.xyz;
#else
    Light L = lights[i];
    float r = L.pos_radius.w;
    vec3 ax = vec3(r, 0, 0), ay = vec3(0, r, 0), az = vec3(0, 0, r);
    vec3 o = L.pos_radius.xyz;
#endif
    float near = g.fwd_near.w, far = g.far_.x;
    vec2 size = vec2(frame.counts.zw);
    zmin = 3.4e38;
    zmax = -3.4e38;
    vec2 smin = vec2(3.4e38), smax = vec2(-3.4e38);
    bool crosses_near = false;
    for (int k = 0; k < 8; ++k) {
        vec3 c = o + ((k & 1) != 0 ? ax : -ax) + ((k & 2) != 0 ? ay : -ay) + ((k & 4) != 0 ? az : -az);
        float z = dot(c, g.fwd_near.xyz);
        zmin = min(zmin, z);
        zmax = max(zmax, z);
        vec4 clip = frame.view_proj * vec4(c, 1.0);
        if (clip.w < near) {
            crosses_near = true;
        } else {
            vec2 s = (clip.xy / clip.w * 0.5 + 0.5) * size;
            smin = min(smin, s);
            smax = max(smax, s);
        }
    }
    t0 = uvec2(0u);
    t1 = uvec2(0u);
    if (zmax < near * (1.0 - DEPTH_MARGIN) || zmin > far * (1.0 + DEPTH_MARGIN)) return false;
    if (crosses_near) {
        smin = vec2(0.0);
        smax = size;
    } else {
        smin -= PIXEL_MARGIN;
        smax += PIXEL_MARGIN;
        if (any(lessThan(smax, vec2(0.0))) || any(greaterThan(smin, size))) return false;
    }
    vec2 tiles = vec2(g.grid.xy - 1u);
    float t = float(g.grid.z);
    t0 = uvec2(clamp(floor(smin / t), vec2(0.0), tiles));
    t1 = uvec2(clamp(floor(smax / t), vec2(0.0), tiles));
    zmin = max(zmin - abs(zmin) * DEPTH_MARGIN, near * (1.0 - DEPTH_MARGIN));
    zmax = min(zmax + abs(zmax) * DEPTH_MARGIN, far * (1.0 + DEPTH_MARGIN));
    return true;
}

#if STAGE == 0
shared uint wg_keys[2];

void main() {
    uint t = gl_LocalInvocationIndex;
    if (t < 2u) wg_keys[t] = 0xFFFFFFFFu;
    barrier();
    uint i = gl_GlobalInvocationID.x;
    uvec2 t0, t1;
    float zmin, zmax;
    if (i < zb.g.sizes.z && item_footprint(i, zb.g, t0, t1, zmin, zmax)) {
        atomicMin(wg_keys[0], float_key(zmin));
        atomicMin(wg_keys[1], float_key(-zmax));
    }
    barrier();
    if (t < 2u && wg_keys[t] != 0xFFFFFFFFu) atomicMin(zb_state[ZB_KEYS + t], wg_keys[t]);
}
#elif STAGE == 1
void main() {
    if (gl_GlobalInvocationID.x != 0u) return;
    float lo = 1.0, hi = 0.0, scale = 0.0;  // no visible item: an empty depth interval
    if (zb_state[ZB_KEYS] != 0xFFFFFFFFu) {
        lo = key_float(zb_state[ZB_KEYS]);
        hi = -key_float(zb_state[ZB_KEYS + 1]);
        scale = float(zb.g.grid.w) / max(hi - lo, 1e-30);  // the depth margin keeps hi > lo
    }
    zb_state[ZB_DEPTH] = floatBitsToUint(lo);
    zb_state[ZB_DEPTH + 1] = floatBitsToUint(hi);
    zb_state[ZB_DEPTH + 2] = floatBitsToUint(scale);
}
#else
shared uint wg_entries[2];

void set_bit(ZbDims g, uint row, uint w, uint bit, uint cw, uint cbit) {
    if (atomicOr(zb_masks[zb_fine(g, row) + w], bit) == 0u) {
        atomicOr(zb_masks[zb_coarse(g, row) + cw], cbit);
        atomicMin(zb_state[ZB_RANGES + 2u * row], w);
        atomicMin(zb_state[ZB_RANGES + 2u * row + 1u], ~w);
    }
}

void main() {
    uint t = gl_LocalInvocationIndex;
    if (t < 2u) wg_entries[t] = 0u;
    barrier();
    uint i = gl_GlobalInvocationID.x;
    ZbDims g = zb.g;
    uvec2 t0, t1;
    float zmin, zmax;
    if (i < g.sizes.z && item_footprint(i, g, t0, t1, zmin, zmax)) {
        uint w = i >> 5u, bit = 1u << (i & 31u);
        uint cw = w >> 5u, cbit = 1u << (w & 31u);
        for (uint ty = t0.y; ty <= t1.y; ++ty)
            for (uint tx = t0.x; tx <= t1.x; ++tx) set_bit(g, ty * g.grid.x + tx, w, bit, cw, cbit);
        float lo = uintBitsToFloat(zb_state[ZB_DEPTH]), scale = uintBitsToFloat(zb_state[ZB_DEPTH + 2]);
        uint b0 = grid_cell(zmin, lo, scale, g.grid.w), b1 = grid_cell(zmax, lo, scale, g.grid.w);
        for (uint b = b0; b <= b1; ++b) set_bit(g, g.sizes.w + b, w, bit, cw, cbit);
        atomicAdd(wg_entries[0], (t1.x - t0.x + 1u) * (t1.y - t0.y + 1u));
        atomicAdd(wg_entries[1], b1 - b0 + 1u);
    }
    barrier();
    if (t < 2u) ADD_COUNT64(zb_stats[2u * t], zb_stats[2u * t + 1u], wg_entries[t]);
}
#endif
