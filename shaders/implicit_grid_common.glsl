// implicit-grid (Ikkala et al., "Hierarchical Bitmask Implicit Grids", GRAPP 2024): the layout
// shared by the build (implicit_grid_build.comp) and the decal and light gathers.
//
// Per world axis a (0 x, 1 y, 2 z) a 1D grid of `res` cells over the union of the items' padded
// camera-relative AABBs; row (a * res + c) is cell c of axis a. Each row has
//   fine mask:   words entries, bit i = item i's interval on axis a overlaps the cell;
//   coarse mask: coarse_words entries, bit w = fine word w of the row is not zero;
//   word range:  the first and last non-zero fine word (the last stored inverted, so that both
//                are atomicMin targets filled with ~0; an empty row has first > last).
// A point's candidates are the AND of its three rows' masks.
#ifndef IMPLICIT_GRID_COMMON_GLSL
#define IMPLICIT_GRID_COMMON_GLSL

#include "contract.glsl"

// IgDims: the grid's uniforms. ig_state[] (uints, filled with ~0 at the start of the build): the
// header harness.layout.IG_STATE (offsets IG_KEYS .. IG_RANGES), then the rows' word ranges.

// ig_masks[] (uints, filled with 0): fine rows first, then coarse rows.
uint ig_fine(IgDims g, uint row) { return row * g.dims.y; }
uint ig_coarse(IgDims g, uint row) { return 3u * g.dims.x * g.dims.y + row * g.dims.z; }
#endif
