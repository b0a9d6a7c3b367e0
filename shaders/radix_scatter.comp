#version 460
// Radix sort, step 3 of 3 (see radix_sort_common.glsl): sort the tile stably by its digit in
// shared memory (four 1-bit splits: zeros first, each side in its old order), then write each
// key and value to hist[digit * tiles + tile] + its rank among the tile's keys of that digit.
// The last tile's missing keys are 0xFFFFFFFF: digit 15 and behind every real key in index
// order, so the stable splits leave them at the tile's end, where no one writes them out.
#include "radix_sort_common.glsl"

shared uint s_key[SORT_WG];
shared uint s_value[SORT_WG];
shared uint s_scan[SORT_WG];
shared uint s_start[RADIX];

void main() {
    uint t = gl_LocalInvocationID.x, tile = gl_WorkGroupID.x, i = gl_GlobalInvocationID.x;
    uint n = pc.params.y;
    uint key = i < n ? keys_in[i] : 0xFFFFFFFFu;
    uint value = i < n ? (pc.params.w != 0u ? i : values_in[i]) : 0u;
    // invocation t always holds the tile's element at position t; the splits move the data
    for (uint b = 0u; b < uint(RADIX_BITS); ++b) {
        uint bit = (digit_of(key) >> b) & 1u;
        s_scan[t] = 1u - bit;
        barrier();
        for (uint off = 1u; off < uint(SORT_WG); off <<= 1) {
            uint add = t >= off ? s_scan[t - off] : 0u;
            barrier();
            s_scan[t] += add;
            barrier();
        }
        uint zeros_through_me = s_scan[t], zeros = s_scan[SORT_WG - 1];
        // ones before me = t - zeros before me
        uint dest = bit == 0u ? zeros_through_me - 1u : zeros + (t - zeros_through_me);
        barrier();  // every invocation has read s_scan[] (the next split rewrites it)
        s_key[dest] = key;
        s_value[dest] = value;
        barrier();
        key = s_key[t];
        value = s_value[t];
        barrier();  // read before the next split's writes
    }
    uint d = digit_of(key);
    // first position of each digit present in the sorted tile
    if (t == 0u || digit_of(s_key[t - 1u]) != d) s_start[d] = t;
    barrier();
    uint tile_keys = min(n - tile * uint(SORT_WG), uint(SORT_WG));
    if (t < tile_keys) {
        uint dest = hist[d * pc.params.z + tile] + (t - s_start[d]);
        keys_out[dest] = key;
        values_out[dest] = value;
    }
}
