#version 460
// Clustered binning: one invocation per item (ITEM_KIND 0: decal oriented boxes, 1: light
// bounding boxes: the cube of half-size r, which holds both the paper's cube and the
// windowed sphere). The item's 8 corners are projected with frame.view_proj; its screen
// rectangle and depth-slice range are widened by a small margin (conservative under float
// rounding) and its index is appended to every cluster in that range with atomicAdd.
// A box with a corner in front of the near plane (view depth < near) is given the whole
// screen for the slices it covers. Entries past capacity are counted but not stored.
#include "frame.glsl"
#include "clustered_common.glsl"

#ifndef ITEM_KIND
#define ITEM_KIND ITEM_DECAL
#endif

layout(local_size_x = CLUSTERED_BIN_WG) in;

layout(std140, set = 1, binding = 0) uniform ClusterGridBlock { ClusterGrid grid; } cg;
layout(std430, set = 1, binding = 1) buffer ClusterCounts { uint cluster_counts[]; };
layout(std430, set = 1, binding = 2) buffer ClusterLists { uint cluster_lists[]; };

const float PIXEL_MARGIN = 1.0;     // pixels
const float DEPTH_MARGIN = 1e-3;    // relative

void item_corners(uint i, out vec3 c[8]) {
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
    for (int k = 0; k < 8; ++k) {
        c[k] = o + ((k & 1) != 0 ? ax : -ax) + ((k & 2) != 0 ? ay : -ay) + ((k & 4) != 0 ? az : -az);
    }
}

void main() {
    uint i = gl_GlobalInvocationID.x;
#if ITEM_KIND == ITEM_DECAL
    uint n = frame.counts.x;
#else
    uint n = frame.counts.y;
#endif
    if (i >= n) return;
    ClusterGrid g = cg.grid;
    float near = g.fwd_near.w, far = g.slicing.x;
    vec2 size = vec2(frame.counts.zw);

    vec3 c[8];
    item_corners(i, c);
    float zmin = 3.4e38, zmax = -3.4e38;
    vec2 smin = vec2(3.4e38), smax = vec2(-3.4e38);
    bool crosses_near = false;
    for (int k = 0; k < 8; ++k) {
        float z = dot(c[k], g.fwd_near.xyz);
        zmin = min(zmin, z);
        zmax = max(zmax, z);
        vec4 clip = frame.view_proj * vec4(c[k], 1.0);
        if (clip.w < near) {
            crosses_near = true;
        } else {
            vec2 s = (clip.xy / clip.w * 0.5 + 0.5) * size;
            smin = min(smin, s);
            smax = max(smax, s);
        }
    }
    // Entirely in front of the near plane or behind the far plane: seen by no pixel.
    if (zmax < near * (1.0 - DEPTH_MARGIN) || zmin > far * (1.0 + DEPTH_MARGIN)) return;
    if (crosses_near) {
        smin = vec2(0.0);
        smax = size;
    } else {
        smin -= PIXEL_MARGIN;
        smax += PIXEL_MARGIN;
        if (any(lessThan(smax, vec2(0.0))) || any(greaterThan(smin, size))) return;
    }
    float t = float(g.dims.w);
    ivec2 t0 = clamp(ivec2(floor(smin / t)), ivec2(0), ivec2(g.dims.xy) - 1);
    ivec2 t1 = clamp(ivec2(floor(smax / t)), ivec2(0), ivec2(g.dims.xy) - 1);
    int k0 = cluster_slice(g, zmin - abs(zmin) * DEPTH_MARGIN);
    int k1 = cluster_slice(g, zmax + abs(zmax) * DEPTH_MARGIN);
    uint cap = g.cap.x;
    for (int k = k0; k <= k1; ++k) {
        for (int ty = t0.y; ty <= t1.y; ++ty) {
            uint row = (uint(k) * g.dims.y + uint(ty)) * g.dims.x;
            for (int tx = t0.x; tx <= t1.x; ++tx) {
                uint cl = row + uint(tx);
                uint slot = atomicAdd(cluster_counts[cl], 1u);
                if (slot < cap) cluster_lists[cl * cap + slot] = i;
            }
        }
    }
}
