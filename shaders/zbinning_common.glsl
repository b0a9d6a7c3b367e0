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

#include "contract.glsl"

// ZbDims: the grid's uniforms. zb_state[] (uints, filled with ~0 at the start of the build): the
// header harness.layout.ZB_STATE (offsets ZB_KEYS .. ZB_RANGES), then the rows' word ranges.

uint zb_rows(ZbDims g) { return g.sizes.w + g.grid.w; }
uint zb_fine(ZbDims g, uint row) { return row * g.sizes.x; }
uint zb_coarse(ZbDims g, uint row) { return zb_rows(g) * g.sizes.x + row * g.sizes.y; }
uint zb_tile_row(ZbDims g, uvec2 pix) {
    uvec2 t = min(pix / g.grid.z, g.grid.xy - 1u);
    return t.y * g.grid.x + t.x;
}
#endif
