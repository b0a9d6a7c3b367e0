// Lambert + GGX (Smith-Schlick visibility, Schlick Fresnel), times N.L.
#ifndef BRDF_GLSL
#define BRDF_GLSL
const float PI = 3.14159265358979;

// Roughness is clamped away from 0: D_GGX is 0/0 at N.H = 1 for a perfect mirror (paper bug 20).
vec3 brdf_eval(vec3 albedo, float roughness, float metalness, vec3 n, vec3 v, vec3 l) {
    float nl = max(dot(n, l), 0.0);
    if (nl <= 0.0) return vec3(0.0);
    float nv = max(dot(n, v), 1e-4);
    vec3 h = normalize(v + l);
    float nh = max(dot(n, h), 0.0);
    float vh = max(dot(v, h), 0.0);
    float r = clamp(roughness, 0.045, 1.0);
    float a2 = r * r * r * r;
    float dd = nh * nh * (a2 - 1.0) + 1.0;
    float D = a2 / (PI * dd * dd);
    float k = (r + 1.0) * (r + 1.0) / 8.0;
    float G = 1.0 / ((nv * (1.0 - k) + k) * (nl * (1.0 - k) + k));
    vec3 f0 = mix(vec3(0.04), albedo, metalness);
    vec3 F = f0 + (1.0 - f0) * pow(1.0 - vh, 5.0);
    vec3 spec = D * G * F / 4.0;
    vec3 diff = (1.0 - F) * (1.0 - metalness) * albedo / PI;
    return (diff + spec) * nl;
}
#define brdf(s, n, v, l) brdf_eval((s).albedo, (s).roughness, (s).metalness, n, v, l)
#endif
