#version 460
#include "frame.glsl"
layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec3 v_position;
layout(location = 2) flat out uint v_material;
void main() {
    Vertex v = vertices[gl_VertexIndex];   // de-indexed triangle list: vertex pulling
    v_normal = v.normal.xyz;
    v_position = v.pos_mat.xyz;
    v_material = floatBitsToUint(v.pos_mat.w);
    gl_Position = frame.view_proj * vec4(v.pos_mat.xyz, 1.0);
}
