// sphere-cull (examples/my_technique): every decal in buffer (= blend) order; a point outside
// the sphere around the box (radius = half diagonal) is no candidate and skips decal_eval.
void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    for (uint i = 0; i < frame.counts.x; ++i) {
        Decal d = decals[i];
        vec3 half_diag = vec3(d.x.w, d.y.w, d.z.w) * SPHERE_CULL_SCALE;
        vec3 r = p - d.center.xyz;
        if (dot(r, r) > dot(half_diag, half_diag)) continue;
        cnt.x++;  // a candidate: the box test runs
        DecalSample x;
        if (decal_eval(d, p, n, x)) {
            cnt.y++;  // a true overlap
            accum_add(acc, d, x);
        }
    }
}
