// The boxes and instance transforms the acceleration-structure techniques (ray-query,
// ray-tracing-pipeline) build from, and the Morton code that orders them: the GPU side of
// techniques/as_boxes.py (padded_boxes, decal_boxes, light_boxes, box_centres, morton_codes32,
// decal_transforms), operation for operation in float32. Every intermediate is `precise` (no fused
// multiply-add) and every operation is a correctly rounded add, subtract or multiply, an abs, a
// min/max or a multiply by a power of two, so the host's numpy float32 gives the same bits: the
// motion = "gpu" path builds the very structures the host path builds.
// Needs the Decal and Light structs (frame.glsl).
#ifndef AS_BOXES_GLSL
#define AS_BOXES_GLSL

// Outward padding of a box [lo, hi]: the exact tests (decal_eval, light_inside) run in float32 on
// camera-relative data, so a point they accept may lie a few ULPs outside the true box; pads =
// (relative to the box's size, relative to its distance from the camera, absolute floor). The
// pad is far larger than the rounding of the sums, so the rounded box stays conservative.
void pad_box(vec3 pads, inout vec3 lo, inout vec3 hi) {
    precise vec3 size = hi - lo;
    precise vec3 mag = max(abs(lo), abs(hi));
    precise vec3 rel = pads.x * size;
    precise vec3 dist = pads.y * mag;
    precise vec3 pad = (rel + dist) + pads.z;
    precise vec3 l = lo - pad;
    precise vec3 h = hi + pad;
    lo = l;
    hi = h;
}

// A decal's world (camera-relative) AABB: centre +- |R| half extents, the half sizes times
// `scale` (ray-query's aabb_scale; 1 = tight), padded.
void decal_box(Decal d, float scale, vec3 pads, out vec3 lo, out vec3 hi) {
    precise vec3 ex = abs(d.x.xyz) * d.x.w;
    precise vec3 ey = abs(d.y.xyz) * d.y.w;
    precise vec3 ez = abs(d.z.xyz) * d.z.w;
    precise vec3 e = ((ex + ey) + ez) * scale;
    precise vec3 l = d.center.xyz - e;
    precise vec3 h = d.center.xyz + e;
    pad_box(pads, l, h);
    lo = l;
    hi = h;
}

// A light's cube of half size r (its cut-off radius), padded: holds the paper's cube and the
// windowed sphere.
void light_box(Light L, vec3 pads, out vec3 lo, out vec3 hi) {
    precise vec3 l = L.pos_radius.xyz - L.pos_radius.w;
    precise vec3 h = L.pos_radius.xyz + L.pos_radius.w;
    pad_box(pads, l, h);
    lo = l;
    hi = h;
}

vec3 box_centre(vec3 lo, vec3 hi) {
    precise vec3 c = (lo + hi) * 0.5;
    return c;
}

// The power of two that spreads an extent over at most 1024 cells: 2^(10 - e) with
// extent = m 2^e, m in [0.5, 1) (frexp), so extent * cells_per_unit is in [512, 1024). A power of
// two, not 1023 / extent: a division need not be correctly rounded on a GPU, a power of two is
// exact everywhere.
vec3 morton_cells_per_unit(vec3 extent) {
    ivec3 e;
    frexp(extent, e);
    return ldexp(vec3(1.0), clamp(10 - e, ivec3(-126), ivec3(127)));
}

uint spread_bits(uint v) {
    v &= 0x3FFu;
    v = (v | (v << 16)) & 0x030000FFu;
    v = (v | (v << 8)) & 0x0300F00Fu;
    v = (v | (v << 4)) & 0x030C30C3u;
    v = (v | (v << 2)) & 0x09249249u;
    return v;
}

// The 30-bit Morton code of point c on the grid of 1024 cells per axis from lo (the items' bounds).
uint morton_code(vec3 c, vec3 lo, vec3 cells_per_unit) {
    precise vec3 f = (c - lo) * cells_per_unit;
    uvec3 q = min(uvec3(f), uvec3(1023u));  // f >= 0: uvec3() truncates, as numpy's astype
    return (spread_bits(q.x) << 2) | (spread_bits(q.y) << 1) | spread_bits(q.z);
}

// Row i of the unit box -> decal box transform (row-major 3x4): axes times half extents in the
// first three columns, the camera-relative centre in the last.
vec4 decal_transform_row(Decal d, int i) {
    precise float a = d.x[i] * d.x.w;
    precise float b = d.y[i] * d.y.w;
    precise float c = d.z[i] * d.z.w;
    return vec4(a, b, c, d.center[i]);
}

#endif
