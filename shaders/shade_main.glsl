// The full-screen shading pass. The generated top-level source includes frame.glsl, the shared
// evaluation, then the decal and light techniques' gather functions, then this:
//   void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix);
//   vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix);
// shade_pixel is the whole pass for one pixel. It runs as a compute dispatch (the main() below)
// or, with SHADE_RAYGEN 1, from a ray-generation shader (rt/shade_raygen.glsl) when a plugged
// technique traces rays through a ray-tracing pipeline.
#ifndef SHADE_RAYGEN
#define SHADE_RAYGEN 0
#endif

void shade_pixel(uvec2 pix) {
    uint w = frame.counts.z, h = frame.counts.w;
    if (pix.x >= w || pix.y >= h) return;
    ivec2 ip = ivec2(pix);
    vec4 pos = imageLoad(gb_position, ip);
    uvec4 cnt = uvec4(0);
    vec3 color;
    if (pos.w == 0.0) {
        color = frame.sun_color.w * vec3(0.55, 0.65, 0.8);  // sky
    } else {
        vec3 p = pos.xyz;
        vec3 gn = imageLoad(gb_normal, ip).xyz;
        Surface s;
        s.albedo = imageLoad(gb_albedo, ip).rgb;
        s.normal = gn;
        vec2 rm = imageLoad(gb_material, ip).xy;
        s.roughness = rm.x;
        s.metalness = rm.y;
        vec3 ng = safe_normal(gn, vec3(0, 1, 0));
        DecalAccum acc;
        accum_init(acc, s);
        gather_decals(acc, p, ng, cnt, pix);
        s = accum_resolve(acc, ng);
        // Write the decorated surface back: passes after shading (light volumes) read it.
        imageStore(gb_albedo, ip, vec4(s.albedo, 1.0));
        imageStore(gb_normal, ip, vec4(s.normal, 1.0));
        imageStore(gb_material, ip, vec4(s.roughness, s.metalness, 0.0, 1.0));
        vec3 v = safe_normal(-p, s.normal);  // the camera is at the origin
        color = s.albedo * frame.sun_dir.w;  // ambient
        color += brdf(s, s.normal, v, frame.sun_dir.xyz) * frame.sun_color.rgb;
        color += gather_lights(s, p, v, cnt, pix);
    }
    // No NaN or inf may reach an output image.
    color = clamp(color, vec3(0.0), vec3(65504.0));
    if (any(isnan(color))) color = vec3(0.0);
    imageStore(out_color, ip, vec4(color, 1.0));
#if COUNTERS
    counters[pix.y * w + pix.x] = cnt;
#endif
}

#if !SHADE_RAYGEN
layout(local_size_x = 8, local_size_y = 8) in;

void main() {
    shade_pixel(gl_GlobalInvocationID.xy);
}
#endif
