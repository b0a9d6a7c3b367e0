// z-binning lights (Drobot 2017) over the lights' cut-off cubes, walked from low to high bit: in
// packed order (LIGHT_BITS_MAPPED 0) the sum runs in brute force's order, in depth order
// (LIGHT_BITS_MAPPED 1) it equals it up to float rounding.
#include "bitmask_common.glsl"
#define ITEM_KIND ITEM_LIGHT
#include "zbinning_gather.glsl"
