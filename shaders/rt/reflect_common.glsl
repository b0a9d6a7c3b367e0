// Ray-traced reflections through a ray-tracing pipeline (include/reflect.glsl with
// REFL_RT_PIPELINE 1): the payload shared by the ray-generation side (trace_scene) and the
// scene's triangle hit group (rt/reflect_hit.rchit) and reflection miss shader
// (rt/reflect_miss.rmiss). The payload's location is local to the shader that declares it.
#ifndef RT_REFLECT_COMMON_GLSL
#define RT_REFLECT_COMMON_GLSL
#define REFL_PAYLOAD_LOCATION 2   // decals use 0, lights 1 (rt/decals_common.glsl, rt/lights_common.glsl)
struct ReflPayload {
    vec2 bary;   // barycentrics of vertices 1 and 2 (hitAttributeEXT of the triangle hit)
    uint prim;   // primitive index = triangle t of vertices[] (3t .. 3t+2)
    uint hit;    // 1: closest hit found, 0: miss
};
#endif
