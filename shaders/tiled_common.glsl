// Tiled culling with per-tile depth bounds and a 2.5D depth mask (Harada et al. 2012, "Forward+";
// Harada, "A 2.5D culling for Forward+", 2012): the layout shared by the cull pass
// (tiled_cull.comp) and the decal and light gathers. Tile t = ty * tiles_x + tx of `tile` pixels
// square; its list is lists[t * capacity ..] in ascending item index, counts[t] its true length
// (past capacity too: the entries past it are dropped and read back as overflow, never silent).
#ifndef TILED_COMMON_GLSL
#define TILED_COMMON_GLSL

#include "contract.glsl"  // TiledGrid, the grid's uniforms

uint tiled_tile_of(TiledGrid g, uvec2 pix) {
    uvec2 t = min(pix / g.dims.z, g.dims.xy - 1u);
    return t.y * g.dims.x + t.x;
}
#endif
