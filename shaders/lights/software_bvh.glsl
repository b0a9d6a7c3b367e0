// software-bvh lights: the lights' padded cut-off cubes in a linear BVH built on the GPU every
// frame (bvh_build.comp), walked at the shading point (bvh_walk.glsl); every leaf cube that holds
// p is a candidate for the light's own cut-off test (light_inside). The sum runs in tree order, so
// it equals brute force's up to float rounding.
#define BVH(name) bvh_light_##name
#define BVH_SET 2
#include "bvh_walk.glsl"

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    if (frame.counts.y == 0u) return sum;  // no lights: no tree
    BVH(begin)();
    uint i;
    while (BVH(next)(p, i)) {
        cnt.z++;
        Light L = lights[i];
        if (light_inside(L, p)) {
            cnt.w++;
            sum += light_eval(L, s, p, v);
        }
    }
    BVH(end)();
    return sum;
}
#undef BVH
#undef BVH_SET
