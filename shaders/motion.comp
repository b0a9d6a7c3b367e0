#version 460
// The closed-form motion of harness/scene/motion.py, evaluated per moving item from the frame
// index: writes the moving items' records of the packed decal (ITEM_KIND 0) or light (1) array
// in place; the items that do not move keep the records uploaded at set-up. Host side:
// harness/render/gpu_motion.py (why the arithmetic is as it is) and harness/layout.py (MOTION_*).
layout(local_size_x = 64) in;

layout(push_constant) uniform MotionParams {
    uvec4 params;  // x: moving items, yzw unused
} pc;

// The one record the host writes per frame (w = 2 pi frame / TURN_FRAMES, spin = SPIN_TURNS w).
layout(std430, set = 0, binding = 0) readonly buffer MotionFrame {
    vec4 circle;  // x cos(w) - 1, y sin(w), z cos(spin), w sin(spin)
} motion;

// One moving item, written once at set-up.
struct MotionItem {
    vec4 base_hi;  // xyz camera-relative position at frame 0 rounded to float32, w = circle radius
    vec4 base_lo;  // xyz what that rounding left (float64 - float32, as float32), w = cos(phase)
    vec4 x;        // xyz the circle's first axis (a decal's local x at frame 0), w = sin(phase)
    vec4 y;        // xyz the circle's second axis (a decal's local y), w = the packed slot (uint bits)
};
layout(std430, set = 0, binding = 1) readonly buffer MotionItems { MotionItem items[]; };

#if ITEM_KIND == 0
struct Decal { vec4 center; vec4 x; vec4 y; vec4 z; uvec4 info; };  // as shaders/include/frame.glsl
layout(std430, set = 0, binding = 2) buffer Decals { Decal decals[]; };
#else
struct Light { vec4 pos_radius; vec4 color_intensity; };  // as shaders/include/frame.glsl
layout(std430, set = 0, binding = 2) buffer Lights { Light lights[]; };
#endif

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= pc.params.x) return;
    MotionItem it = items[k];
    uint slot = floatBitsToUint(it.y.w);
    float r = it.base_hi.w, cp = it.base_lo.w, sp = it.x.w;
    // `precise` everywhere: the host does these float32 products and sums one rounding at a
    // time; a fused multiply-add here would differ from it in the last bit.
    // cos(phase + w) - cos(phase) by the angle-sum rule with cos(w) - 1 (no cancellation).
    precise float c = cp * motion.circle.x - sp * motion.circle.y;
    precise float s = sp * motion.circle.x + cp * motion.circle.y;
    precise float rc = r * c;
    precise float rs = r * s;
    precise vec3 off = rc * it.x.xyz + rs * it.y.xyz;
    // base (hi + lo, float64's precision) + off rounded once to float32, as the host's float64
    // sum is: Knuth's two-sum of hi and off, then the small parts.
    precise vec3 sum = it.base_hi.xyz + off;
    precise vec3 bv = sum - it.base_hi.xyz;
    precise vec3 err = (it.base_hi.xyz - (sum - bv)) + (off - bv);
    precise vec3 pos = sum + (err + it.base_lo.xyz);
#if ITEM_KIND == 0
    float cs = motion.circle.z, sn = motion.circle.w;
    precise vec3 x = cs * it.x.xyz + sn * it.y.xyz;  // turned about local z
    precise vec3 y = cs * it.y.xyz - sn * it.x.xyz;
    decals[slot].center.xyz = pos;
    decals[slot].x.xyz = x;
    decals[slot].y.xyz = y;
#else
    lights[slot].pos_radius.xyz = pos;
#endif
}
