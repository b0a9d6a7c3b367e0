// Decal blending (design §3). `ordered`: "over" per attribute in buffer order (= (layer,
// weight, index) order). `layered-wboit`: per layer a weighted average sum(w a x)/sum(w a)
// with coverage 1 - prod(1 - a); layers composited in fixed order.
#ifndef BLEND_GLSL
#define BLEND_GLSL
#include "frame.glsl"
#include "decal.glsl"

struct DecalAccum {
    Surface s;
#if BLEND_MODE == BLEND_LAYERED_WBOIT
    vec3 albedo[DECAL_LAYERS];
    vec3 normal[DECAL_LAYERS];
    vec2 rm[DECAL_LAYERS];
    float w[DECAL_LAYERS];
    float t[DECAL_LAYERS];
#endif
};

void accum_init(inout DecalAccum acc, Surface s) {
    acc.s = s;
#if BLEND_MODE == BLEND_LAYERED_WBOIT
    for (int i = 0; i < DECAL_LAYERS; ++i) {
        acc.albedo[i] = vec3(0); acc.normal[i] = vec3(0); acc.rm[i] = vec2(0); acc.w[i] = 0.0; acc.t[i] = 1.0;
    }
#endif
}

void accum_add(inout DecalAccum acc, Decal d, DecalSample x) {
    float a = x.alpha;
#if BLEND_MODE == BLEND_LAYERED_WBOIT
    uint L = min(d.info.y, uint(DECAL_LAYERS - 1));
    float wa = d.center.w * a;
    acc.albedo[L] += wa * x.albedo;
    acc.normal[L] += wa * x.normal;
    acc.rm[L] += wa * x.rough_metal;
    acc.w[L] += wa;
    acc.t[L] *= 1.0 - a;
#else
    acc.s.albedo = mix(acc.s.albedo, x.albedo, a);
    acc.s.normal = mix(acc.s.normal, x.normal, a);
    acc.s.roughness = mix(acc.s.roughness, x.rough_metal.x, a);
    acc.s.metalness = mix(acc.s.metalness, x.rough_metal.y, a);
#endif
}

// Normalise a blended normal; opposite normals can cancel, so fall back instead of NaN.
vec3 safe_normal(vec3 n, vec3 fallback) {
    float l2 = dot(n, n);
    return l2 > 1e-12 ? n * inversesqrt(l2) : fallback;
}

Surface accum_resolve(DecalAccum acc, vec3 geometric_normal) {
    Surface s = acc.s;
#if BLEND_MODE == BLEND_LAYERED_WBOIT
    for (int i = 0; i < DECAL_LAYERS; ++i) {
        if (acc.w[i] > 0.0) {
            float c = 1.0 - acc.t[i];
            float inv = 1.0 / acc.w[i];
            s.albedo = mix(s.albedo, acc.albedo[i] * inv, c);
            s.normal = mix(s.normal, acc.normal[i] * inv, c);
            s.roughness = mix(s.roughness, acc.rm[i].x * inv, c);
            s.metalness = mix(s.metalness, acc.rm[i].y * inv, c);
        }
    }
#endif
    s.normal = safe_normal(s.normal, geometric_normal);
    return s;
}
#endif
