// ray-tracing-pipeline lights: set 2 and the payload shared by lights_gather.glsl (raygen side)
// and the hit group (aabb_report.glsl + lights_anyhit.glsl). Same structure as ray-query lights:
// one BLAS of the lights' bounding cubes (Morton-sorted), primitive -> light index via rtl_map[].
#ifndef RT_LIGHTS_COMMON_GLSL
#define RT_LIGHTS_COMMON_GLSL
layout(set = 2, binding = 0) uniform accelerationStructureEXT rtl_accel;
layout(std430, set = 2, binding = 1) readonly buffer RtlMap { uint rtl_map[]; };

#define RTL_PAYLOAD_LOCATION 1
struct RtlPayload {
    Surface s;   // the decorated surface
    vec3 p;      // shading point (camera-relative), also the ray origin
    vec3 v;      // towards the camera
    vec3 sum;    // radiance of the lights applied so far
    uvec2 cnt;   // candidates, lights applied
};
#endif
