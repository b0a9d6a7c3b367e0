#version 460
#extension GL_EXT_ray_tracing : require
// Closest-hit shader of the scene's triangle hit group (opaque geometry, reflection rays): the
// committed triangle and its barycentrics, exactly what the ray-query flavour reads with
// rayQueryGetIntersectionPrimitiveIndexEXT / ...BarycentricsEXT.
#include "rt/reflect_common.glsl"
layout(location = REFL_PAYLOAD_LOCATION) rayPayloadInEXT ReflPayload refl_pl;
hitAttributeEXT vec2 refl_bary;

void main() {
    refl_pl.bary = refl_bary;
    refl_pl.prim = uint(gl_PrimitiveID);
    refl_pl.hit = 1u;
}
