// No decals in the shading pass (none in the scene, or applied in an earlier pass).
void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {}
