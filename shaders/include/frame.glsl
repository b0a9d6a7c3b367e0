// Frame-wide data shared by every pass (set 0). Positions are camera-relative: the host
// subtracts the camera position in float64, so precision does not fall off with the distance
// from the origin (vulkan-stack.md, "Precision"). The host writes these structs and binds set 0
// through harness/layout.py; tests/test_layout.py checks the two agree.
#ifndef FRAME_GLSL
#define FRAME_GLSL

#define MAX_LAYERS 4
// The layers a frame's decals use (the host sets it; 1..MAX_LAYERS): the size of the
// layered-wboit accumulators.
#ifndef DECAL_LAYERS
#define DECAL_LAYERS MAX_LAYERS
#endif
#define BLEND_ORDERED 0
#define BLEND_LAYERED_WBOIT 1
#define FALLOFF_PAPER 0
#define FALLOFF_WINDOWED 1
#define FALLOFF_PHYSICAL 2

layout(std140, set = 0, binding = 0) uniform FrameUniforms {
    mat4 view_proj;       // camera-relative world -> clip
    mat4 inv_view_proj;   // clip -> camera-relative world
    vec4 sun_dir;         // xyz towards the sun, w = ambient
    vec4 sun_color;       // rgb radiance, w = sky brightness
    uvec4 counts;         // decals, lights, width, height
    vec4 params;          // x = tau, y = angle fade on (1) / off (0), z = d^2 clamp, w unused
} frame;

struct Vertex { vec4 pos_mat; vec4 normal; };  // xyz camera-relative, w = material id (bits)
layout(std430, set = 0, binding = 1) readonly buffer Vertices { Vertex vertices[]; };
struct Material { vec4 albedo_rough; vec4 metal; };
layout(std430, set = 0, binding = 2) readonly buffer Materials { Material materials[]; };

// Decals, sorted on the host by (layer, weight, index): buffer order is blend order.
struct Decal {
    vec4 center;   // xyz camera-relative centre, w = weight
    vec4 x;        // unit local axes in world; w = half extent along that axis
    vec4 y;
    vec4 z;        // projection axis (out of the decorated surface)
    uvec4 info;    // material, layer, original index, opacity (float bits)
};
layout(std430, set = 0, binding = 3) readonly buffer Decals { Decal decals[]; };
struct DecalMaterial { vec4 rough_metal; };
layout(std430, set = 0, binding = 4) readonly buffer DecalMaterials { DecalMaterial decal_materials[]; };
layout(set = 0, binding = 5) uniform sampler2DArray decal_albedo_tex;
layout(set = 0, binding = 6) uniform sampler2DArray decal_normal_tex;

struct Light { vec4 pos_radius; vec4 color_intensity; };  // xyz camera-relative, w = cut-off radius
layout(std430, set = 0, binding = 7) readonly buffer Lights { Light lights[]; };

// The shading data a G-buffer holds and decals modify.
struct Surface { vec3 albedo; vec3 normal; float roughness; float metalness; };

// Work counters per pixel: decal candidates, decal true overlaps, light candidates, lights applied.
layout(std430, set = 0, binding = 8) buffer Counters { uvec4 counters[]; };

// Bindings 9-13: the G-buffer and output images (gbuffer_io.glsl). Declared where used:
//   14: vb_id, r32ui visibility buffer, triangle id + 1 (shade_main.glsl, SHADE_PATH 2);
//   15: refl_mask, r32ui reflection rays traced per pixel (reflect.glsl, REFLECTIONS);
//   16: scene_accel, the scene's triangle TLAS (reflect.glsl; only in the layout with reflections).

#endif
