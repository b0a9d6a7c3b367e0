// implicit-grid's gather for one item kind (ITEM_KIND; decals/implicit_grid.glsl and
// lights/implicit_grid.glsl): the candidates at p are the AND of the bitmasks of p's cells on the
// three world axes (built by implicit_grid_build.comp). Works at any point (reflection hits too):
// the grid lives in camera-relative world space and covers every item.
#include "bitmask_common.glsl"
#include "implicit_grid_common.glsl"

#define BM_DIMS IgDims
#include "bitmask_set.glsl"

// p's row on each axis; false where p is outside the union of the items' boxes on an axis.
bool BM(rows)(vec3 p, uvec2 pix, out uvec3 row) {
    uint res = BM(dims).g.dims.x;
    for (uint a = 0u; a < 3u; ++a) {
        if (!(p[a] >= uintBitsToFloat(BM(state)[IG_ORIGIN + a]) && p[a] <= uintBitsToFloat(BM(state)[IG_TOP + a])))
            return false;
        row[a] = a * res + grid_cell(p[a], uintBitsToFloat(BM(state)[IG_ORIGIN + a]),
                                     uintBitsToFloat(BM(state)[IG_SCALE + a]), res);
    }
    return true;
}
uint BM(fine)(uint row) { return ig_fine(BM(dims).g, row); }
uint BM(coarse)(uint row) { return ig_coarse(BM(dims).g, row); }

#define BM_ROWS 3
#define BM_RANGES IG_RANGES
#include "bitmask_walk.glsl"
