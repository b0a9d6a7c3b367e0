// z-binning's gather for one item kind (ITEM_KIND; decals/zbinning.glsl and lights/zbinning.glsl):
// the candidates of a pixel are its screen tile's bitmask AND its z-bin's bitmask, inside both
// rows' word ranges (built by zbinning_build.comp). Screen space: no lookups at reflection hits.
#include "bitmask_common.glsl"
#include "zbinning_common.glsl"

#define BM_DIMS ZbDims
#include "bitmask_set.glsl"

// The pixel's tile row and its view depth's bin row; false nearer or farther than every visible
// item's depth range (or with no item visible).
bool BM(rows)(vec3 p, uvec2 pix, out uvec3 row) {
    ZbDims g = BM(dims).g;
    float z = dot(p, g.fwd_near.xyz);
    if (!(z >= uintBitsToFloat(BM(state)[ZB_DEPTH]) && z <= uintBitsToFloat(BM(state)[ZB_DEPTH + 1]))) return false;
    row.x = zb_tile_row(g, pix);
    row.y = g.sizes.w + grid_cell(z, uintBitsToFloat(BM(state)[ZB_DEPTH]), uintBitsToFloat(BM(state)[ZB_DEPTH + 2]),
                                  g.grid.w);
    return true;
}
uint BM(fine)(uint row) { return zb_fine(BM(dims).g, row); }
uint BM(coarse)(uint row) { return zb_coarse(BM(dims).g, row); }

#define BM_ROWS 2
#define BM_RANGES ZB_RANGES
#include "bitmask_walk.glsl"
