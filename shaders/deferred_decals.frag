#version 460
// deferred-decals: evaluate decal v_decal at this pixel's G-buffer point and blend it "over"
// the albedo / normal / material attachments (alpha = sample alpha: mix(dst, src, a) = ordered).
// Only the position image (or, POSITION_FROM_DEPTH, the depth buffer) and a copy of the
// undecorated normal are read: the other G-buffer images are this pass's attachments.
// POSITION_FROM_DEPTH (param position = "depth", the classic Kim & Pope reconstruction): the
// camera-relative point is inv_view_proj * (pixel-centre NDC, depth); the depth image is this
// pass's depth attachment with depth writes off (read-only), in GENERAL layout, sampled here.
#include "frame.glsl"
#include "decal.glsl"
layout(early_fragment_tests) in;   // depth test before the shader: counters see passing fragments only

layout(set = 0, binding = BINDING_GB_POSITION, FORMAT_GB_POSITION) uniform readonly image2D gb_position;
layout(set = 1, binding = 0, FORMAT_GB_NORMAL) uniform readonly image2D ng_copy;   // G-buffer normal before decals
layout(std430, set = 1, binding = 1) buffer DecalCounts { uvec2 dcount[]; };
#if POSITION_FROM_DEPTH
layout(set = 1, binding = 2) uniform sampler2D depth_tex;   // the frame's depth buffer (d32/d24s8/d16)
#endif

layout(location = 0) flat in uint v_decal;
layout(location = 0) out vec4 o_albedo;
layout(location = 1) out vec4 o_normal;
layout(location = 2) out vec4 o_material;

void main() {
    ivec2 ip = ivec2(gl_FragCoord.xy);
    uint pix = uint(ip.y) * frame.counts.z + uint(ip.x);
#if COUNTERS
    atomicAdd(dcount[pix].x, 1u);
#endif
#if POSITION_FROM_DEPTH
    float z = texelFetch(depth_tex, ip, 0).r;
    if (z >= 1.0) discard;                          // cleared depth: sky
    vec2 ndc = (vec2(ip) + 0.5) / vec2(frame.counts.zw) * 2.0 - 1.0;
    vec4 hp = frame.inv_view_proj * vec4(ndc, z, 1.0);
    vec4 pos = vec4(hp.xyz / hp.w, 1.0);
#else
    vec4 pos = imageLoad(gb_position, ip);
    if (pos.w == 0.0) discard;
#endif
    vec3 ng = vec3(0.0, 1.0, 0.0);
    if (frame.params.y > 0.5) {   // the angle fade needs the normal (as shade_main: safe_normal(gn))
        vec3 gn = imageLoad(ng_copy, ip).xyz;
        float l2 = dot(gn, gn);
        ng = l2 > 1e-12 ? gn * inversesqrt(l2) : vec3(0.0, 1.0, 0.0);
    }
    Decal d = decals[v_decal];
    DecalSample x;
    if (!decal_eval(d, pos.xyz, ng, x)) discard;
#if COUNTERS
    atomicAdd(dcount[pix].y, 1u);
#endif
    float a = x.alpha;
    o_albedo = vec4(x.albedo, a);
    o_normal = vec4(x.normal, a);
    o_material = vec4(x.rough_metal, 0.0, a);
}
