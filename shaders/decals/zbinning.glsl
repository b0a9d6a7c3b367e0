// z-binning decals (Drobot 2017), walked from low to high bit: with bits in packed order
// (DECAL_BITS_MAPPED 0) decals come in (layer, weight, index) blend order, as brute force, so
// `ordered` is exact; depth-ordered bits (DECAL_BITS_MAPPED 1, Drobot's) are for layered-wboit only.
#include "bitmask_common.glsl"
#define ITEM_KIND ITEM_DECAL
#include "zbinning_gather.glsl"
