// LSD radix sort of uint32 keys with a uint32 payload (the permutation), 4 bits a pass, as in
// Satish, Harris and Garland 2009 ("Designing efficient sorting algorithms for manycore GPUs"):
//   radix_histogram.comp  per tile (one workgroup, SORT_WG keys): how many keys have each digit
//   radix_scan.comp       one workgroup: exclusive scan of the histograms in (digit, tile) order,
//                         so hist[d * tiles + t] becomes where tile t's digit-d keys start
//   radix_scatter.comp    per tile: a stable local sort by the digit (four 1-bit splits in shared
//                         memory), then each key goes to its digit's start + its rank in the tile
// Every step keeps index order among equal digits, so the sort is stable: equal keys keep the
// order of their indices. The host (techniques/gpu_sort.py) records the passes once and
// ping-pongs between two key/value buffer pairs.
#include "contract.glsl"  // RADIX_BITS, RADIX_SORT_WG, SortParams
#define RADIX (1 << RADIX_BITS)
#define SORT_WG RADIX_SORT_WG
layout(local_size_x = SORT_WG) in;

// `pc` is the block's one member: its members are SortParams' (generated), read as pc.<member>.
layout(push_constant) uniform SortParamsBlock { SortParams pc; };

layout(std430, set = 0, binding = 0) readonly buffer KeysIn { uint keys_in[]; };
layout(std430, set = 0, binding = 1) readonly buffer ValuesIn { uint values_in[]; };
layout(std430, set = 0, binding = 2) writeonly buffer KeysOut { uint keys_out[]; };
layout(std430, set = 0, binding = 3) writeonly buffer ValuesOut { uint values_out[]; };
layout(std430, set = 0, binding = 4) buffer Histograms { uint hist[]; };

uint digit_of(uint key) { return (key >> pc.params.x) & uint(RADIX - 1); }
