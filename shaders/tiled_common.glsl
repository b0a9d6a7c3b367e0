// Tiled culling with per-tile depth bounds and a 2.5D depth mask (Harada et al. 2012, "Forward+";
// Harada, "A 2.5D culling for Forward+", 2012): the layout shared by the cull pass
// (tiled_cull.comp) and the decal and light gathers. Tile t = ty * tiles_x + tx of `tile` pixels
// square; its list is lists[t * capacity ..] in ascending item index, counts[t] its true length
// (past capacity too: the entries past it are dropped and read back as overflow, never silent).
#ifndef TILED_COMMON_GLSL
#define TILED_COMMON_GLSL

struct TiledGrid {
    vec4 fwd;    // xyz: camera forward (row 2 of the view rotation); w: 1 where a light's cut-off
                 // is the paper's cube of half-size r, 0 where it is the windowed sphere
    uvec4 dims;  // tiles_x, tiles_y, tile size in pixels, capacity per tile
};

uint tiled_tile_of(TiledGrid g, uvec2 pix) {
    uvec2 t = min(pix / g.dims.z, g.dims.xy - 1u);
    return t.y * g.dims.x + t.x;
}
#endif
