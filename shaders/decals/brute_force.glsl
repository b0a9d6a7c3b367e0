// The reference: every decal for every pixel, in buffer (= blend) order.
void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
    uint count = frame.counts.x;
    for (uint i = 0; i < count; ++i) {
        DecalSample x;
#ifdef BF_EXTRA_WORK
        float w = p.x + float(i);  // injected slowdown (param extra_work): never changes the result
        for (int k = 0; k < BF_EXTRA_WORK; ++k) w = sin(w) * 1.0001 + 0.5;
        if (w == 12345.0) continue;  // never taken, but keeps the loop alive (counters may be off)
#endif
        if (decal_eval(decals[i], p, n, x)) {
            cnt.y++;
            accum_add(acc, decals[i], x);
        }
    }
    cnt.x += count;
}
