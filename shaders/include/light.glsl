// The one light evaluation every technique calls (design §3): BRDF * max(N.L, 0) * colour *
// I * falloff(d). r = sqrt(I / tau) is computed on the host into pos_radius.w.
#ifndef LIGHT_GLSL
#define LIGHT_GLSL
#include "frame.glsl"
#include "brdf.glsl"

// The paper's AABB test: inside the cube of half-size r around the light? One definition for the
// paper falloff's cut-off (light_inside) and for the paper-cube option of the ray-query and
// ray-tracing-pipeline lights, so all of them decide a point on a cube face alike.
bool light_in_cube(Light L, vec3 p) {
    return all(lessThanEqual(abs(p - L.pos_radius.xyz), vec3(L.pos_radius.w)));
}

// Inside the light's cut-off volume? paper: the cube of half-size r (light_in_cube);
// windowed: the sphere; physical: everywhere.
bool light_inside(Light L, vec3 p) {
#if FALLOFF == FALLOFF_PAPER
    return light_in_cube(L, p);
#elif FALLOFF == FALLOFF_WINDOWED
    vec3 d = p - L.pos_radius.xyz;
    float r = L.pos_radius.w;
    return dot(d, d) <= r * r;
#else
    return true;
#endif
}

float light_falloff(float d2, float r) {
    float f = 1.0 / max(d2, frame.params.z);  // d^2 clamped: a light on a surface stays finite
#if FALLOFF == FALLOFF_WINDOWED
    float q = d2 / max(r * r, 1e-30);
    float w = clamp(1.0 - q * q, 0.0, 1.0);
    f *= w * w;
#endif
    return f;
}

vec3 light_eval(Light L, Surface s, vec3 p, vec3 V) {
    vec3 d = L.pos_radius.xyz - p;
    float d2 = dot(d, d);
    vec3 l = d2 > 0.0 ? d * inversesqrt(d2) : s.normal;
    return brdf(s, s.normal, V, l) * L.color_intensity.rgb * (L.color_intensity.w * light_falloff(d2, L.pos_radius.w));
}
#endif
