#version 460
#include "frame.glsl"
layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec3 v_position;
layout(location = 2) flat out uint v_material;
layout(location = 3) flat out uint v_triangle;  // visibility buffer: triangle t = vertices 3t..3t+2
// The forward path runs this shader in two pipelines (depth pre-pass, then shading with depth
// test EQUAL): invariant makes both compute bit-identical depths.
invariant gl_Position;
void main() {
    Vertex v = vertices[gl_VertexIndex];   // de-indexed triangle list: vertex pulling
    v_normal = v.normal.xyz;
    v_position = v.pos_mat.xyz;
    v_material = floatBitsToUint(v.pos_mat.w);
    v_triangle = uint(gl_VertexIndex) / 3u;  // the same for all 3 vertices: any provoking vertex works
    gl_Position = frame.view_proj * vec4(v.pos_mat.xyz, 1.0);
}
