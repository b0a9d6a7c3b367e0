// Shared by the bitmask techniques (implicit-grid, z-binning): item bounds, the order-preserving
// float keys their per-frame bounds reductions use, and the one cell function that binning and
// lookups both call.
//
// Bitmask layout: bit b is bit (b & 31) of word b >> 5; word w is bit (w & 31) of coarse word
// w >> 5. A coarse bit is set where the fine word is not zero, so a walk skips 32 empty words with
// one test. Bit b is packed item b (blend order) unless a technique maps bits to items (its
// `order` parameter): walking the set bits from low to high then visits items in ascending packed
// index, the brute-force (and `ordered` blend) order.
#ifndef BITMASK_COMMON_GLSL
#define BITMASK_COMMON_GLSL

#include "contract.glsl"

// An unsigned key with the float's order (for atomicMin on floats): positive floats get the
// sign bit set, negative ones are inverted. Scene input is finite (validated at load).
uint float_key(float f) {
    uint b = floatBitsToUint(f);
    return (b & 0x80000000u) != 0u ? ~b : (b | 0x80000000u);
}

float key_float(uint k) {
    return uintBitsToFloat((k & 0x80000000u) != 0u ? (k & 0x7FFFFFFFu) : ~k);
}

// Outward padding of an item's bounds: the exact tests (decal_eval, light_inside) run in float32
// on camera-relative data, so a point they accept may lie a few ULPs outside the item's box; the
// padded interval still holds it, and the exact test decides. (The same margins as ray-query.)
void pad_bounds(inout vec3 lo, inout vec3 hi) {
    vec3 ext = max(hi - lo, vec3(0.0));
    vec3 mag = max(abs(lo), abs(hi));
    vec3 pad = 1e-4 * ext + 4e-7 * mag + 1e-7;
    lo -= pad;
    hi += pad;
}

// The padded world (camera-relative) AABB of a decal's oriented box.
void decal_bounds(Decal d, out vec3 lo, out vec3 hi) {
    vec3 e = abs(d.x.xyz) * d.x.w + abs(d.y.xyz) * d.y.w + abs(d.z.xyz) * d.z.w;
    lo = d.center.xyz - e;
    hi = d.center.xyz + e;
    pad_bounds(lo, hi);
}

// The padded cube of half-size r around a light: holds the paper's cube and the windowed sphere.
void light_bounds(Light L, out vec3 lo, out vec3 hi) {
    float r = L.pos_radius.w;
    lo = L.pos_radius.xyz - r;
    hi = L.pos_radius.xyz + r;
    pad_bounds(lo, hi);
}

// The cell of coordinate x on a 1D grid of `res` cells that starts at `origin` with `scale` cells
// per unit, clamped to [0, res - 1] (clamped as a float first: int() of a huge float is undefined).
// Binning and lookups call this same function, and it is monotonic in x, so a point inside an
// item's padded interval lands in one of the cells the item was binned into.
uint grid_cell(float x, float origin, float scale, uint res) {
    return uint(clamp(floor((x - origin) * scale), 0.0, float(res - 1u)));
}

// A 64-bit counter as a (low, high) pair of uints in a buffer: binned entries can pass 2^32 on
// devices with large buffers. A macro: atomics need the buffer variable itself, not a copy.
#define ADD_COUNT64(lo, hi, v) { uint before_ = atomicAdd(lo, v); if (before_ + (v) < before_) atomicAdd(hi, 1u); }
#endif
