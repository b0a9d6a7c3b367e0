// The gather of a bitmask technique for one item kind: the candidates of a point are the AND of
// the bitmasks of a few rows (cells, tiles, bins), walked inside the intersection of the rows'
// word ranges, 32 words at a time through the coarse masks (word by word with BM_FLAT), and bit by bit from low to high, so
// items come in ascending bit order (blend order unless the bits are mapped, bitmask_common.glsl).
// Included once per kind after bitmask_set.glsl (no include guard); it defines gather_decals or
// gather_lights (ITEM_KIND) and then forgets every parameter, so the other kind can include it
// again. The technique defines before it:
//   BM_ROWS (2 or 3) rows per point, BM_RANGES the index of the word ranges in BM(state)[];
//   bool BM(rows)(vec3 p, uvec2 pix, out uvec3 row): the point's rows; false where no item can be;
//   uint BM(fine)(uint row), uint BM(coarse)(uint row): where a row's masks start in BM(masks)[].

// The AND of word k of the rows' masks that start at base.
uint BM(and_rows)(uvec3 base, uint k) {
    uint m = ~0u;
    for (uint r = 0u; r < BM_ROWS; ++r) m &= BM(masks)[base[r] + k];
    return m;
}

#if ITEM_KIND == ITEM_DECAL
void gather_decals(inout DecalAccum acc, vec3 p, vec3 n, inout uvec4 cnt, uvec2 pix) {
#define BM_RESULT
#else
vec3 gather_lights(Surface s, vec3 p, vec3 v, inout uvec4 cnt, uvec2 pix) {
    vec3 sum = vec3(0.0);
#define BM_RESULT sum
#endif
    uvec3 row;
    // No items of this kind (frame.counts x: decals, y: lights): nothing was built.
    if (frame.counts[ITEM_KIND] == 0u || !BM(rows)(p, pix, row)) return BM_RESULT;
    // The words that can be non-zero in every row: the intersection of their word ranges (the
    // last word is stored inverted, so the smallest last is the largest stored value).
    uint first = 0u, last_inv = 0u;
    uvec3 fine, coarse;
    for (uint r = 0u; r < BM_ROWS; ++r) {
        first = max(first, BM(state)[BM_RANGES + 2u * row[r]]);
        last_inv = max(last_inv, BM(state)[BM_RANGES + 2u * row[r] + 1u]);
        fine[r] = BM(fine)(row[r]);
        coarse[r] = BM(coarse)(row[r]);
    }
    uint last = ~last_inv;
    if (first > last) return BM_RESULT;
#if BM_FLAT
    // No coarse level: every word of the range is ANDed, empty or not. The two loop heads share
    // one body, so both settings visit the same bits in the same order (the same image).
    for (uint w = first; w <= last; ++w) {
        {
#else
    for (uint cw = first >> 5u; cw <= (last >> 5u); ++cw) {
        uint words = BM(and_rows)(coarse, cw);
        while (words != 0u) {
            uint w = cw * 32u + uint(findLSB(words));
            words &= words - 1u;
#endif
            uint bits = BM(and_rows)(fine, w);
            while (bits != 0u) {
                uint i = BM_ITEM(w * 32u + uint(findLSB(bits)));
                bits &= bits - 1u;
#if ITEM_KIND == ITEM_DECAL
                cnt.x++;
                DecalSample x;
                if (decal_eval(decals[i], p, n, x)) {
                    cnt.y++;
                    accum_add(acc, decals[i], x);
                }
#else
                cnt.z++;
                if (light_inside(lights[i], p)) {
                    cnt.w++;
                    sum += light_eval(lights[i], s, p, v);
                }
#endif
            }
        }
    }
    return BM_RESULT;
}

#undef BM_RESULT
#undef BM_ROWS
#undef BM_RANGES
#undef BM_ITEM
#undef BM_MAPPED
#undef BM_FLAT
#undef BM_SET
#undef BM_DIMS
#undef BM
#undef ITEM_KIND
