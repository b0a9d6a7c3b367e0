// The one decal evaluation every technique calls (design §3). Returns false when p is outside
// the oriented box; a true return is a "true overlap" even when the resulting alpha is 0.
#ifndef DECAL_GLSL
#define DECAL_GLSL
#include "frame.glsl"

struct DecalSample { vec3 albedo; vec3 normal; vec2 rough_metal; float alpha; };

// Centre first, then project on the axes: exact for small boxes far from the origin.
vec3 decal_local(Decal d, vec3 p) {
    vec3 r = p - d.center.xyz;
    return vec3(dot(r, d.x.xyz) / d.x.w, dot(r, d.y.xyz) / d.y.w, dot(r, d.z.xyz) / d.z.w);
}

bool decal_inside(Decal d, vec3 p) {
    vec3 l = decal_local(d, p);
    return all(lessThanEqual(abs(l), vec3(1.0)));
}

bool decal_eval(Decal d, vec3 p, vec3 n, out DecalSample s) {
    vec3 l = decal_local(d, p);
    s.alpha = 0.0;
    if (any(greaterThan(abs(l), vec3(1.0)))) return false;
    uint mat = d.info.x;
    vec3 uvw = vec3(l.xy * 0.5 + 0.5, float(mat));
    vec4 a = textureLod(decal_albedo_tex, uvw, 0.0);
    vec3 tn = textureLod(decal_normal_tex, uvw, 0.0).xyz * 2.0 - 1.0;
    // Angle fade on N . projection axis, so that steep surfaces inside the box do not streak.
    float fade = frame.params.y > 0.5 ? smoothstep(0.2, 0.5, dot(n, d.z.xyz)) : 1.0;
    s.alpha = a.a * uintBitsToFloat(d.info.w) * fade;
    s.albedo = a.rgb;
    s.normal = d.x.xyz * tn.x + d.y.xyz * tn.y + d.z.xyz * tn.z;
    s.rough_metal = decal_materials[mat].rough_metal.xy;
    return true;
}
#endif
