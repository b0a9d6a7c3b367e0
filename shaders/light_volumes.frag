#version 460
// light-volumes: add light v_light at this pixel (G-buffer holds the decorated surface: the
// shading pass wrote it back). Counts candidates (.z) and lights applied (.w) in counters[].
#include "frame.glsl"
#include "light.glsl"
layout(early_fragment_tests) in;   // depth test first: counters see passing fragments only

layout(set = 0, binding = BINDING_GB_ALBEDO, FORMAT_GB_ALBEDO) uniform readonly image2D gb_albedo;
layout(set = 0, binding = BINDING_GB_NORMAL, FORMAT_GB_NORMAL) uniform readonly image2D gb_normal;
layout(set = 0, binding = BINDING_GB_MATERIAL, FORMAT_GB_MATERIAL) uniform readonly image2D gb_material;
layout(set = 0, binding = BINDING_GB_POSITION, FORMAT_GB_POSITION) uniform readonly image2D gb_position;

layout(location = 0) flat in uint v_light;
layout(location = 0) out vec4 o_color;

void main() {
    ivec2 ip = ivec2(gl_FragCoord.xy);
    uint pix = uint(ip.y) * frame.counts.z + uint(ip.x);
#if COUNTERS
    atomicAdd(counters[pix].z, 1u);
#endif
    vec4 pos = imageLoad(gb_position, ip);
    if (pos.w == 0.0) discard;
    vec3 p = pos.xyz;
    Light L = lights[v_light];
    if (!light_inside(L, p)) discard;
#if COUNTERS
    atomicAdd(counters[pix].w, 1u);
#endif
    Surface s;
    s.albedo = imageLoad(gb_albedo, ip).rgb;
    vec3 n = imageLoad(gb_normal, ip).xyz;
    float l2 = dot(n, n);
    s.normal = l2 > 1e-12 ? n * inversesqrt(l2) : vec3(0.0, 1.0, 0.0);
    vec2 rm = imageLoad(gb_material, ip).xy;
    s.roughness = rm.x;
    s.metalness = rm.y;
    float pl2 = dot(p, p);
    vec3 v = pl2 > 1e-12 ? -p * inversesqrt(pl2) : s.normal;   // safe_normal(-p, s.normal)
    vec3 c = clamp(light_eval(L, s, p, v), vec3(0.0), vec3(65504.0));
    if (any(isnan(c))) c = vec3(0.0);
    o_color = vec4(c, 0.0);
}
