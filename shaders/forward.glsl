// Forward path, shading pass: the fragment main of the generated shading source (frame.py
// appends this after shade_main.glsl, SHADE_PATH == SHADE_FORWARD). Runs after a depth pre-pass
// with depth test EQUAL and no depth write, so every covered pixel is shaded once (the visible
// fragment). early_fragment_tests: the shader writes counters[] (and the reflection mask), so the
// depth test must run BEFORE it, or occluded fragments would write too.
layout(early_fragment_tests) in;
layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec3 v_position;
layout(location = 2) flat in uint v_material;
layout(location = 0) out vec4 o_color;

void main() {
    uvec2 pix = uvec2(gl_FragCoord.xy);
    Material m = materials[v_material];
    vec3 n = safe_normal(v_normal, vec3(0.0, 1.0, 0.0));
    if (dot(n, v_position) > 0.0) n = -n;  // as gbuffer.frag: shade the side facing the camera
    Surface s;
    s.albedo = m.albedo_rough.rgb;
    s.normal = n;
    s.roughness = m.albedo_rough.w;
    s.metalness = m.metal.x;
    uvec4 cnt = uvec4(0);
    vec3 color = finite_color(shade_surface(pix, v_position, s, n, cnt));
    o_color = vec4(color, 1.0);
#if COUNTERS
    counters[pix.y * frame.counts.z + pix.x] = cnt;
#endif
}
