// No local lights in the shading pass (none in the scene, or added by a later pass).
vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) { return vec3(0.0); }
