// ray-query lights (Hansen & Peters, i3D 2021 poster): the lights' bounding cubes (centre +- r)
// live in their own acceleration structure; a zero-length ray query at the shading point
// enumerates every cube that contains it, and the light's own cut-off test decides:
// light_inside (cube for FALLOFF_PAPER, sphere for windowed) or, with RQL_PAPER_CUBE, the cube
// (light_in_cube, the paper's behaviour) whatever the falloff.
layout(set = 2, binding = 0) uniform accelerationStructureEXT rql_accel;
layout(std430, set = 2, binding = 1) readonly buffer RqlMap { uint rql_map[]; };

vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
    if (frame.counts.y == 0u) return sum;  // no lights: the structure is an empty placeholder
    rayQueryEXT rq;
    rayQueryInitializeEXT(rq, rql_accel, gl_RayFlagsNoOpaqueEXT, 0xFFu, p, 0.0, vec3(0.0, 0.0, 1.0), 1e-30);
    while (rayQueryProceedEXT(rq)) {
        if (rayQueryGetIntersectionTypeEXT(rq, false) != gl_RayQueryCandidateIntersectionAABBEXT) continue;
        uint i = rql_map[uint(rayQueryGetIntersectionPrimitiveIndexEXT(rq, false))];
        cnt.z++;
        Light L = lights[i];
#if RQL_PAPER_CUBE
        bool inside = light_in_cube(L, p);
#else
        bool inside = light_inside(L, p);
#endif
        if (inside) {
            cnt.w++;
            sum += light_eval(L, s, p, v);
        }
    }
    return sum;
}
