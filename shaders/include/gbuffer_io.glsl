// The G-buffer as storage images (set 0, bindings 9-13), for full-screen compute passes.
#ifndef GBUFFER_IO_GLSL
#define GBUFFER_IO_GLSL
layout(set = 0, binding = 9, rgba16f) uniform image2D gb_albedo;     // rgb albedo
layout(set = 0, binding = 10, rgba16f) uniform image2D gb_normal;    // xyz normal (blended, unnormalised)
layout(set = 0, binding = 11, rgba16f) uniform image2D gb_material;  // roughness, metalness
layout(set = 0, binding = 12, rgba32f) uniform image2D gb_position;  // xyz camera-relative, w = 1 on geometry
layout(set = 0, binding = 13, rgba32f) uniform image2D out_color;    // linear radiance
#endif
