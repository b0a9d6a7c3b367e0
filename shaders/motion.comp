#version 460
// The closed-form motion of harness/scene/motion.py, evaluated per item from the frame index:
// writes the records of the packed decal (ITEM_KIND 0) or light (1) array in place. Without
// re-placement (REPLACE 0) it runs over the moving items and the others keep the records
// uploaded at set-up; with re-placement from the pool (REPLACE 1, decals only) it runs over every
// decal slot: picks the slot's own frame-0 placement or the pool placement of its latest
// re-placement, then moves it if the slot moves. Host side: harness/render/gpu_motion.py (why
// the arithmetic is as it is) and harness/layout.py (MOTION_*).
#include "contract.glsl"  // Decal, Light, MOTION_WG, the Motion* records
layout(local_size_x = MOTION_WG) in;

#ifndef REPLACE
#define REPLACE 0
#endif

// `pc` and `motion` are their blocks' one members: MotionParams and MotionFrame (generated).
layout(push_constant) uniform MotionParamsBlock { MotionParams pc; };
layout(std430, set = 0, binding = 0) readonly buffer MotionFrameBlock { MotionFrame motion; };

layout(std430, set = 0, binding = 3) readonly buffer MotionTurns { MotionTurn turns[]; };

#if ITEM_KIND == ITEM_DECAL
layout(std430, set = 0, binding = 2) buffer Decals { Decal decals[]; };
#else
layout(std430, set = 0, binding = 2) buffer Lights { Light lights[]; };
#endif

// base (hi + lo: a camera-relative float64 position) moved r along a circle spanned by ax, ay
// from the start at phase (cos cp, sin sp), rounded once to float32 as the host's float64 sum.
vec3 circled(vec3 hi, vec3 lo, float r, float cp, float sp, vec3 ax, vec3 ay, vec4 circle) {
    // `precise` everywhere: the host does these float32 products and sums one rounding at a
    // time; a fused multiply-add here would differ from it in the last bit.
    // cos(phase + w) - cos(phase) by the angle-sum rule with cos(w) - 1 (no cancellation).
    precise float c = cp * circle.x - sp * circle.y;
    precise float s = sp * circle.x + cp * circle.y;
    precise float rc = r * c;
    precise float rs = r * s;
    precise vec3 off = rc * ax + rs * ay;
    // Knuth's two-sum of hi and off, then the small parts.
    precise vec3 sum = hi + off;
    precise vec3 bv = sum - hi;
    precise vec3 err = (hi - (sum - bv)) + (off - bv);
    precise vec3 pos = sum + (err + lo);
    return pos;
}

#if REPLACE == 0
layout(std430, set = 0, binding = 1) readonly buffer MotionItems { MotionItem items[]; };

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= pc.params.x) return;
    MotionItem it = items[k];
    uint slot = floatBitsToUint(it.y.w);
    vec4 circle = turns[motion.frame.x].circle;
    vec3 pos = circled(it.base_hi.xyz, it.base_lo.xyz, it.base_hi.w, it.base_lo.w, it.x.w, it.x.xyz, it.y.xyz,
                       circle);
#if ITEM_KIND == ITEM_DECAL
    float cs = circle.z, sn = circle.w;
    precise vec3 x = cs * it.x.xyz + sn * it.y.xyz;  // turned about local z
    precise vec3 y = cs * it.y.xyz - sn * it.x.xyz;
    decals[slot].center.xyz = pos;
    decals[slot].x.xyz = x;
    decals[slot].y.xyz = y;
#else
    lights[slot].pos_radius.xyz = pos;
#endif
}
#else
layout(std430, set = 0, binding = 1) readonly buffer MotionSlots { MotionSlot slots[]; };

layout(std430, set = 0, binding = 4) readonly buffer MotionPlacements { MotionPlacement placements[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;  // the packed slot
    uint n = pc.params.x, pool = pc.params.z;
    if (i >= n) return;
    MotionSlot s = slots[i];
    uint d = floatBitsToUint(s.phase.w);  // the decal's index in the scene: the order re-placement goes in
    // the event's pool placement e mod P with no product that can overflow: (n a) mod P comes
    // from the host, one pass fewer subtracts n mod P (all terms < n + 2P)
    bool this_pass = d < motion.frame.y;
    uint src = i;
    if (this_pass || motion.frame.w != 0u) {
        uint back = this_pass ? 0u : pool - pc.params.y;
        src = n + (d + motion.frame.z + back) % pool;
    }
    MotionPlacement p = placements[src];
    if (s.phase.z != 0.0) {
        vec4 circle = turns[motion.frame.x].circle;
        decals[i].center.xyz = circled(p.base_hi.xyz, p.base_lo.xyz, p.base_hi.w, s.phase.x, s.phase.y,
                                       p.x.xyz, p.y.xyz, circle);
        float cs = circle.z, sn = circle.w;
        precise vec3 x = cs * p.x.xyz + sn * p.y.xyz;  // turned about local z
        precise vec3 y = cs * p.y.xyz - sn * p.x.xyz;
        decals[i].x = vec4(x, p.x.w);
        decals[i].y = vec4(y, p.y.w);
    } else {
        // hi + lo rounds to hi: the float64 centre rounded once, as the host's
        precise vec3 pos = p.base_hi.xyz + p.base_lo.xyz;
        decals[i].center.xyz = pos;
        decals[i].x = p.x;
        decals[i].y = p.y;
    }
    decals[i].z = p.z;
}
#endif
