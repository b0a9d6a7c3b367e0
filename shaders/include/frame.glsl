// Frame-wide data shared by every pass (set 0). Positions are camera-relative: the host
// subtracts the camera position in float64, so precision does not fall off with the distance
// from the origin (vulkan-stack.md, "Precision"). The structs, binding numbers and ids come from
// contract.glsl, generated from harness/layout.py (`python -m harness.gen_contract`).
#ifndef FRAME_GLSL
#define FRAME_GLSL

#include "contract.glsl"

// The layers a frame's decals use (the host sets it; 1..MAX_LAYERS): the size of the
// layered-wboit accumulators.
#ifndef DECAL_LAYERS
#define DECAL_LAYERS MAX_LAYERS
#endif

// `frame` is the block's one member, so the members are FrameData's (generated) and the
// shaders read them as frame.<member>.
layout(std140, set = 0, binding = BINDING_FRAME_UNIFORMS) uniform FrameUniforms { FrameData frame; };

layout(std430, set = 0, binding = BINDING_VERTICES) readonly buffer Vertices { Vertex vertices[]; };
layout(std430, set = 0, binding = BINDING_MATERIALS) readonly buffer Materials { Material materials[]; };
layout(std430, set = 0, binding = BINDING_DECALS) readonly buffer Decals { Decal decals[]; };
layout(std430, set = 0, binding = BINDING_DECAL_MATERIALS) readonly buffer DecalMaterials { DecalMaterial decal_materials[]; };
layout(set = 0, binding = BINDING_DECAL_ALBEDO_TEX) uniform sampler2DArray decal_albedo_tex;
layout(set = 0, binding = BINDING_DECAL_NORMAL_TEX) uniform sampler2DArray decal_normal_tex;
layout(std430, set = 0, binding = BINDING_LIGHTS) readonly buffer Lights { Light lights[]; };

// The shading data a G-buffer holds and decals modify.
struct Surface { vec3 albedo; vec3 normal; float roughness; float metalness; };

// Work counters per pixel: decal candidates, decal true overlaps, light candidates, lights applied.
layout(std430, set = 0, binding = BINDING_COUNTERS) buffer Counters { uvec4 counters[]; };

// The G-buffer and output images are declared in gbuffer_io.glsl; declared where used:
//   vb_id, the visibility buffer: triangle id + 1 (shade_main.glsl, SHADE_PATH 2);
//   refl_mask, the reflection rays traced per pixel (reflect.glsl, REFLECTIONS);
//   scene_accel, the scene's triangle TLAS (reflect.glsl; only in the layout with reflections).

#endif
