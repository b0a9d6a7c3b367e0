#version 460
// deferred-decals: one box (12 triangles) per decal; decal i = gl_VertexIndex / 36, so primitive
// order is buffer order = (layer, weight, index) blend order. Corners camera-relative:
// centre + sum(+-axis * half_extent), slightly inflated (conservative; the exact test decides).
#include "frame.glsl"
layout(location = 0) flat out uint v_decal;

// Corner c: bit 0 -> +x, bit 1 -> +y, bit 2 -> +z. Triangles CCW around the outward normal.
const int BOX[36] = int[36](1, 3, 7, 1, 7, 5,   0, 4, 6, 0, 6, 2,   // +x, -x
                            2, 6, 7, 2, 7, 3,   0, 1, 5, 0, 5, 4,   // +y, -y
                            4, 5, 7, 4, 7, 6,   0, 2, 3, 0, 3, 1);  // +z, -z

void main() {
    uint i = uint(gl_VertexIndex) / 36u;
    int c = BOX[gl_VertexIndex % 36];
    Decal d = decals[i];
    vec3 s = vec3((c & 1) != 0 ? 1.0 : -1.0, (c & 2) != 0 ? 1.0 : -1.0, (c & 4) != 0 ? 1.0 : -1.0);
    vec3 he = vec3(d.x.w, d.y.w, d.z.w) * (1.0 + INFLATE_REL) + INFLATE_ABS;
    vec3 p = d.center.xyz + d.x.xyz * (s.x * he.x) + d.y.xyz * (s.y * he.y) + d.z.xyz * (s.z * he.z);
    v_decal = i;
    gl_Position = frame.view_proj * vec4(p, 1.0);
}
