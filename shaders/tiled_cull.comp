#version 460
// Tiled 2.5D culling: one workgroup per screen tile, for decals or lights (ITEM_KIND).
//   1. the tile's view-depth range [zmin, zmax] from its geometry pixels (sky pixels shade nothing,
//      so they do not widen it): their G-buffer positions (deferred), or with DEPTH_SOURCE 1 the
//      depth buffer (forward's pre-pass, the visibility pass), each pixel as the view-depth
//      interval its depth +- DEPTH_SLACK maps to (the point the shading pass shades lies at the
//      stored depth only up to rounding and the format's step);
//   2. the 2.5D mask: the range cut into 32 equal slices, bit k set where a pixel's depth falls in
//      slice k (Harada's 2.5D culling: depth discontinuities leave empty slices between surfaces);
//   3. every item (decal: its oriented box; light: its cut-off cube or sphere) against the tile's
//      four side planes, [zmin, zmax] and the mask, by its extent along each plane's normal and
//      along the view axis (item_extent), in chunks
//      of 256 items: the survivors of a chunk are ranked by a prefix count over a shared bitmask,
//      so the shared list and the global list are in ascending item index with no sort, and
//      `ordered` blending walks them in blend order.
// All three tests are conservative (padded extents, a pixel of margin around the tile); the exact
// oriented-box or cut-off test is the gather's.
#include "frame.glsl"
#include "gbuffer_io.glsl"
#include "bitmask_common.glsl"
#include "tiled_common.glsl"

#ifndef ITEM_KIND
#define ITEM_KIND ITEM_DECAL
#endif
#ifndef DEPTH_SOURCE
#define DEPTH_SOURCE 0
#endif
#define CHUNK 256u
#define SLICES 32u
layout(local_size_x = 256) in;

layout(std140, set = 1, binding = 0) uniform TiledGridBlock { TiledGrid g; } tg;
layout(std430, set = 1, binding = 1) buffer TileCounts { uint tile_counts[]; };
layout(std430, set = 1, binding = 2) buffer TileLists { uint tile_lists[]; };
#if DEPTH_SOURCE
layout(set = 1, binding = 3) uniform sampler2D depth_tex;  // the frame's depth buffer (d32/d24s8/d16)
#endif

const float PIXEL_MARGIN = 1.0;  // pixels around the tile's rectangle

shared uint s_zkey[2];        // float_key(zmin), float_key(-zmax)
shared uint s_mask;           // the 2.5D depth mask
shared uint s_hit[CHUNK / 32u];
shared uint s_list[CHUNK];    // the chunk's survivors, in index order
shared uint s_count;          // entries of the tile so far (past capacity too)

// Monotone in z, so a depth inside an item's [lo, hi] lands in a slice of its [slice(lo), slice(hi)].
uint depth_slice(float z, float zmin, float scale) {
    return uint(clamp(floor((z - zmin) * scale), 0.0, float(SLICES - 1u)));
}

// Slices s0..s1 (s0 <= s1) as bits.
uint slice_bits(uint s0, uint s1) {
    return (0xFFFFFFFFu >> (31u - s1)) & (0xFFFFFFFFu << s0);
}

#if DEPTH_SOURCE
// The view depth of the point at normalised depth d on the camera ray through ndc (camera-relative,
// the camera at the origin): monotone in d.
float view_depth(vec2 ndc, float d, vec3 fwd) {
    vec4 q = frame.inv_view_proj * vec4(ndc, d, 1.0);
    return dot(q.xyz, fwd) / q.w;
}
#endif

// The view-depth interval [z0, z1] that holds the point shaded at tile pixel k (z0 = z1 from the
// G-buffer positions: they are that point), or false (outside the frame, or sky).
bool pixel_depth(uint k, uvec2 origin, uint tile, vec3 fwd, out float z0, out float z1) {
    uvec2 px = origin + uvec2(k % tile, k / tile);
    z0 = z1 = 0.0;
    if (any(greaterThanEqual(px, frame.counts.zw))) return false;
#if DEPTH_SOURCE
    float d = texelFetch(depth_tex, ivec2(px), 0).r;
    if (d >= 1.0) return false;  // the cleared depth: no fragment passed the depth test there
    vec2 ndc = (vec2(px) + 0.5) / vec2(frame.counts.zw) * 2.0 - 1.0;
    z0 = view_depth(ndc, max(d - DEPTH_SLACK, 0.0), fwd);
    z1 = view_depth(ndc, min(d + DEPTH_SLACK, 1.0), fwd);
    return true;
#else
    vec4 pos = imageLoad(gb_position, ivec2(px));
    z0 = z1 = dot(pos.xyz, fwd);
    return pos.w != 0.0;
#endif
}

// The item's half-width along unit direction u (its support): an oriented box's (decal; a light's
// cube of half-size r under the paper falloff) sum_k |u.a_k| h_k, the windowed light sphere's r.
// Exact for a box against a plane, so the side-plane and depth tests are as tight as a box allows;
// padded for float32 rounding of the exact test and of the depths.
float item_extent(uint i, vec3 u, vec3 c, float light_cube) {
#if ITEM_KIND == ITEM_DECAL
    Decal d = decals[i];
    float e = abs(dot(u, d.x.xyz)) * d.x.w + abs(dot(u, d.y.xyz)) * d.y.w + abs(dot(u, d.z.xyz)) * d.z.w;
#else
    float r = lights[i].pos_radius.w;
    float e = light_cube != 0.0 ? r * (abs(u.x) + abs(u.y) + abs(u.z)) : r;
#endif
    return e + 1e-4 * e + 1e-6 * length(c) + 1e-7;
}

vec3 item_centre(uint i) {
#if ITEM_KIND == ITEM_DECAL
    return decals[i].center.xyz;
#else
    return lights[i].pos_radius.xyz;
#endif
}

void main() {
    TiledGrid g = tg.g;
    uint lid = gl_LocalInvocationIndex, tile = g.dims.z, cap = g.dims.w;
    uint t = gl_WorkGroupID.y * g.dims.x + gl_WorkGroupID.x;
    uvec2 origin = gl_WorkGroupID.xy * tile;
    vec3 fwd = g.fwd.xyz;
    if (lid < 2u) s_zkey[lid] = 0xFFFFFFFFu;
    if (lid == 0u) { s_mask = 0u; s_count = 0u; }
    barrier();
    float z0, z1;
    for (uint k = lid; k < tile * tile; k += CHUNK) {
        if (pixel_depth(k, origin, tile, fwd, z0, z1)) {
            atomicMin(s_zkey[0], float_key(z0));
            atomicMin(s_zkey[1], float_key(-z1));
        }
    }
    barrier();
    bool empty = s_zkey[0] == 0xFFFFFFFFu;  // uniform: no geometry, no list
    float zmin = empty ? 1.0 : key_float(s_zkey[0]), zmax = empty ? 0.0 : -key_float(s_zkey[1]);
    float scale = float(SLICES) / max(zmax - zmin, 1e-30);
    for (uint k = lid; k < tile * tile && !empty; k += CHUNK) {
        if (pixel_depth(k, origin, tile, fwd, z0, z1))
            atomicOr(s_mask, slice_bits(depth_slice(z0, zmin, scale), depth_slice(z1, zmin, scale)));
    }
    barrier();
    uint mask = s_mask;

    // Side planes through the eye (positions are camera-relative) from the rows of view_proj:
    // x_ndc >= lo.x is row0 - lo.x row3 >= 0, and so on; normalised, so that n.c + w is a distance.
    vec2 size = vec2(frame.counts.zw);
    vec2 lo = (vec2(origin) - PIXEL_MARGIN) / size * 2.0 - 1.0;
    vec2 hi = (vec2(origin + tile) + PIXEL_MARGIN) / size * 2.0 - 1.0;
    mat4 m = frame.view_proj;
    vec4 rx = vec4(m[0][0], m[1][0], m[2][0], m[3][0]);
    vec4 ry = vec4(m[0][1], m[1][1], m[2][1], m[3][1]);
    vec4 rw = vec4(m[0][3], m[1][3], m[2][3], m[3][3]);
    vec4 planes[4] = vec4[4](rx - lo.x * rw, hi.x * rw - rx, ry - lo.y * rw, hi.y * rw - ry);
    for (int s = 0; s < 4; ++s) planes[s] /= max(length(planes[s].xyz), 1e-30);

#if ITEM_KIND == ITEM_DECAL
    uint n = frame.counts.x;
#else
    uint n = frame.counts.y;
#endif
    uint wi = lid >> 5u, bit = 1u << (lid & 31u);
    for (uint base = 0u; base < n && !empty; base += CHUNK) {
        if (lid < CHUNK / 32u) s_hit[lid] = 0u;
        barrier();
        uint i = base + lid;
        bool hit = false;
        if (i < n) {
            vec3 c = item_centre(i);
            float zc = dot(c, fwd), r = item_extent(i, fwd, c, g.fwd.w);
            hit = zc + r >= zmin && zc - r <= zmax;
            for (int s = 0; s < 4 && hit; ++s)
                hit = dot(planes[s].xyz, c) + planes[s].w >= -item_extent(i, planes[s].xyz, c, g.fwd.w);
            if (hit) {
                uint s0 = depth_slice(zc - r, zmin, scale), s1 = depth_slice(zc + r, zmin, scale);
                hit = (mask & slice_bits(s0, s1)) != 0u;
            }
        }
        if (hit) atomicOr(s_hit[wi], bit);
        barrier();
        uint before = s_count, total = 0u, rank = bitCount(s_hit[wi] & (bit - 1u));
        for (uint w = 0u; w < CHUNK / 32u; ++w) {
            uint c = uint(bitCount(s_hit[w]));
            total += c;
            if (w < wi) rank += c;
        }
        if (hit) s_list[rank] = i;
        barrier();
        if (lid < total && before + lid < cap) tile_lists[t * cap + before + lid] = s_list[lid];
        barrier();  // every read of s_count, s_hit and s_list is done
        if (lid == 0u) s_count = before + total;
    }
    barrier();
    if (lid == 0u) tile_counts[t] = s_count;
}
