#version 460
#extension GL_EXT_ray_tracing : require
// Miss shader of reflection rays (miss index 1 of the shading pipeline): nothing hit, the sky.
#include "rt/reflect_common.glsl"
layout(location = REFL_PAYLOAD_LOCATION) rayPayloadInEXT ReflPayload refl_pl;

void main() {
    refl_pl.hit = 0u;
}
