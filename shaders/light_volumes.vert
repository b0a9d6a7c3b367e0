#version 460
// light-volumes: instance = light; the proxy (unit in-radius, CCW outward) is scaled to the
// light's cut-off radius, slightly inflated (conservative; the exact test decides).
#include "frame.glsl"
layout(std430, set = 1, binding = 0) readonly buffer Proxy { vec4 proxy[]; };
layout(location = 0) flat out uint v_light;
void main() {
    Light L = lights[gl_InstanceIndex];
    float s = L.pos_radius.w * (1.0 + INFLATE_REL) + INFLATE_ABS;
    vec3 p = L.pos_radius.xyz + s * proxy[gl_VertexIndex].xyz;
    v_light = uint(gl_InstanceIndex);
    gl_Position = frame.view_proj * vec4(p, 1.0);
}
