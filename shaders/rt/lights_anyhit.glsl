// ray-tracing-pipeline lights, any-hit: one invocation per bounding-cube candidate: count, the
// light's own cut-off test (light_inside, or light_in_cube with RTL_PAPER_CUBE), light_eval into
// the payload, then ignore the intersection so traversal continues.
#include "rt/lights_common.glsl"
layout(location = RTL_PAYLOAD_LOCATION) rayPayloadInEXT RtlPayload rtl_pl;

void main() {
    uint i = rtl_map[uint(gl_PrimitiveID)];
    rtl_pl.cnt.x++;
    Light L = lights[i];
    vec3 p = rtl_pl.p;
#if RTL_PAPER_CUBE
    bool inside = light_in_cube(L, p);
#else
    bool inside = light_inside(L, p);
#endif
    if (inside) {
        rtl_pl.cnt.y++;
        rtl_pl.sum += light_eval(L, rtl_pl.s, p, rtl_pl.v);
    }
    ignoreIntersectionEXT;
}
