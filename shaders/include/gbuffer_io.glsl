// The G-buffer as storage images (set 0), for full-screen compute passes.
#ifndef GBUFFER_IO_GLSL
#define GBUFFER_IO_GLSL
#include "contract.glsl"
layout(set = 0, binding = BINDING_GB_ALBEDO, rgba16f) uniform image2D gb_albedo;     // rgb albedo
layout(set = 0, binding = BINDING_GB_NORMAL, rgba16f) uniform image2D gb_normal;    // xyz normal (blended, unnormalised)
layout(set = 0, binding = BINDING_GB_MATERIAL, rgba16f) uniform image2D gb_material;  // roughness, metalness
layout(set = 0, binding = BINDING_GB_POSITION, rgba32f) uniform image2D gb_position;  // xyz camera-relative, w = 1 on geometry
layout(set = 0, binding = BINDING_OUT_COLOR, rgba32f) uniform image2D out_color;    // linear radiance
#endif
