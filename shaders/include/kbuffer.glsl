// The per-pixel k-buffer that gives `ordered` blending to techniques which find a point's decals
// in no fixed order (ray-query, software-bvh): the KBUF_K topmost true hits, kept sorted by packed
// index (= (layer, weight, index) blend order) and composited after the search. Hits beyond KBUF_K
// drop the lowest ones; the caller counts them (`dropped`). Expects KBUF_K and the shared decal
// evaluation (decal.glsl, blend.glsl).
#ifndef KBUFFER_GLSL
#define KBUFFER_GLSL

void kbuf_insert(inout uint kb[KBUF_K], inout uint nk, inout uint dropped, uint i) {
    if (nk < uint(KBUF_K)) {  // insert, ascending
        uint j = nk++;
        while (j > 0u && kb[j - 1u] > i) { kb[j] = kb[j - 1u]; --j; }
        kb[j] = i;
    } else {                  // full: keep the KBUF_K topmost (largest index) hits
        ++dropped;
        if (i > kb[0]) {
            uint j = 0u;
            while (j + 1u < uint(KBUF_K) && kb[j + 1u] < i) { kb[j] = kb[j + 1u]; ++j; }
            kb[j] = i;
        }
    }
}

// One candidate decal i of a search at p: counted (cnt.x) and tested exactly; a true hit (cnt.y) is
// kept for the k-buffer (ordered) or accumulated at once (the order-independent modes), so every
// technique built on this file judges candidates alike. kb, nk and dropped serve ordered only.
void kbuf_candidate(uint i, vec3 p, vec3 n, inout DecalAccum acc, inout uvec4 cnt,
                    inout uint kb[KBUF_K], inout uint nk, inout uint dropped) {
    cnt.x++;
#if BLEND_MODE == BLEND_ORDERED
    if (!decal_inside(decals[i], p)) return;
    cnt.y++;
    kbuf_insert(kb, nk, dropped, i);
#else
    DecalSample x;
    if (decal_eval(decals[i], p, n, x)) {
        cnt.y++;
        accum_add(acc, decals[i], x);
    }
#endif
}

// The kept hits, in blend order.
void kbuf_blend(inout DecalAccum acc, uint kb[KBUF_K], uint nk, vec3 p, vec3 n) {
    for (uint j = 0u; j < nk; ++j) {
        DecalSample x;
        if (decal_eval(decals[kb[j]], p, n, x)) accum_add(acc, decals[kb[j]], x);
    }
}

#endif
