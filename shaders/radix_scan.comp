#version 460
// Radix sort, step 2 of 3 (see radix_sort_common.glsl): an exclusive scan of all RADIX x tiles
// counts, in place, by one workgroup walking them in chunks of SORT_WG with a running carry
// (a Hillis-Steele scan per chunk). One workgroup keeps it plain: the array is 16 counts a tile,
// 64 Ki entries at 1M keys.
#include "radix_sort_common.glsl"

shared uint s[SORT_WG];

void main() {
    uint t = gl_LocalInvocationID.x;
    uint total = uint(RADIX) * pc.params.z;
    uint carry = 0u;
    for (uint base = 0u; base < total; base += uint(SORT_WG)) {
        uint i = base + t;
        uint v = i < total ? hist[i] : 0u;
        s[t] = v;
        barrier();
        for (uint off = 1u; off < uint(SORT_WG); off <<= 1) {
            uint add = t >= off ? s[t - off] : 0u;
            barrier();
            s[t] += add;
            barrier();
        }
        if (i < total) hist[i] = carry + s[t] - v;
        carry += s[SORT_WG - 1];
        barrier();  // every invocation has read s[] before the next chunk overwrites it
    }
}
