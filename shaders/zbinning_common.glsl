// z-binning (Drobot, "Improved culling for tiled and clustered rendering", SIGGRAPH 2017): the
// layout shared by the build (zbinning_build.comp) and the decal and light gathers.
//
// Rows are screen tiles (row t = ty * tiles_x + tx, `tile` pixels square) followed by z-bins
// (row num_tiles + b): `bins` slices of equal view depth between the nearest and farthest depth
// of the visible items (found each frame). Each row has
//   fine mask:   words entries, bit i = item i's screen rectangle touches the tile / its view-
//                depth range overlaps the bin;
//   coarse mask: coarse_words entries, bit w = fine word w of the row is not zero;
//   word range:  the first and last non-zero fine word (the last stored inverted: both are
//                atomicMin targets filled with ~0; an empty row has first > last). For a bin this
//                is Drobot's [min, max] index range, over blend-order indices.
// A pixel's candidates are its tile's mask AND its bin's mask, inside both ranges.
#ifndef ZBINNING_COMMON_GLSL
#define ZBINNING_COMMON_GLSL

struct ZbDims {
    uvec4 grid;      // tiles_x, tiles_y, tile size in pixels, bins
    uvec4 sizes;     // words, coarse_words, items, num_tiles
    vec4 fwd_near;   // xyz: camera forward (row 2 of the view rotation), w: near
    vec4 far_;       // x: far
};

// zb_state[] (uints, filled with ~0 at the start of the build; the host reads the header as
// harness.layout.ZB_STATE_HEADER):
#define ZB_KEYS 0      // [0]: float_key(min depth), [1]: float_key(-max depth) of the visible items
#define ZB_DEPTH 4     // [4]: floatBits of the first bin's depth, [5]: of the last bin's end, [6]: bins per unit
#define ZB_RANGES 8    // [8 + 2 row]: first non-zero word, [8 + 2 row + 1]: ~last non-zero word

uint zb_rows(ZbDims g) { return g.sizes.w + g.grid.w; }
uint zb_fine(ZbDims g, uint row) { return row * g.sizes.x; }
uint zb_coarse(ZbDims g, uint row) { return zb_rows(g) * g.sizes.x + row * g.sizes.y; }
uint zb_tile_row(ZbDims g, uvec2 pix) {
    uvec2 t = min(pix / g.grid.z, g.grid.xy - 1u);
    return t.y * g.grid.x + t.x;
}
#endif
