#version 460
// deferred-decals, "normal_copy": the angle fade needs the undecorated G-buffer normal, but the
// decal draw blends into the normal image (reading it there would be a feedback loop), so this
// pass copies it first to a scratch image of the normal's format (bit-exact).
#include "frame.glsl"
layout(local_size_x = DEFERRED_COPY_WG, local_size_y = DEFERRED_COPY_WG) in;
layout(set = 0, binding = BINDING_GB_NORMAL, FORMAT_GB_NORMAL) uniform readonly image2D gb_normal;
layout(set = 1, binding = 0, FORMAT_GB_NORMAL) uniform writeonly image2D ng_copy;
void main() {
    ivec2 ip = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(ip), frame.counts.zw))) return;
    imageStore(ng_copy, ip, imageLoad(gb_normal, ip));
}
