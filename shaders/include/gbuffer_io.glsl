// The G-buffer as storage images (set 0), for full-screen compute passes.
#ifndef GBUFFER_IO_GLSL
#define GBUFFER_IO_GLSL
#include "contract.glsl"
layout(set = 0, binding = BINDING_GB_ALBEDO, FORMAT_GB_ALBEDO) uniform image2D gb_albedo;     // rgb albedo
layout(set = 0, binding = BINDING_GB_NORMAL, FORMAT_GB_NORMAL) uniform image2D gb_normal;    // xyz normal (blended, unnormalised)
layout(set = 0, binding = BINDING_GB_MATERIAL, FORMAT_GB_MATERIAL) uniform image2D gb_material;  // roughness, metalness
layout(set = 0, binding = BINDING_GB_POSITION, FORMAT_GB_POSITION) uniform image2D gb_position;  // xyz camera-relative, w = 1 on geometry
layout(set = 0, binding = BINDING_OUT_COLOR, FORMAT_OUT_COLOR) uniform image2D out_color;    // linear radiance
#endif
