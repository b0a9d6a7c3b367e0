#version 460
#include "frame.glsl"
layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec3 v_position;
layout(location = 2) flat in uint v_material;
layout(location = 0) out vec4 o_albedo;
layout(location = 1) out vec4 o_normal;
layout(location = 2) out vec4 o_material;
layout(location = 3) out vec4 o_position;
void main() {
    Material m = materials[v_material];
    vec3 n = normalize(v_normal);
    // Meshes from files are not reliably wound: shade the side that faces the camera.
    if (dot(n, v_position) > 0.0) n = -n;
    o_albedo = vec4(m.albedo_rough.rgb, 1.0);
    o_normal = vec4(n, 1.0);
    o_material = vec4(m.albedo_rough.w, m.metal.x, 0.0, 1.0);
    o_position = vec4(v_position, 1.0);
}
