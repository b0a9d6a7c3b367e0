// The reference: every decal for every pixel, in buffer (= blend) order.
void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    uint count = frame.counts.x;
    for (uint i = 0; i < count; ++i) {
        DecalSample x;
        if (decal_eval(decals[i], p, n, x)) {
            cnt.y++;
            accum_add(acc, decals[i], x);
        }
    }
    cnt.x += count;
}
