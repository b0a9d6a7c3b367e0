// The descriptor set of a bitmask technique (implicit-grid, z-binning) for one item kind, as
// BitmaskStructure.bindings() makes it: included once per kind, so no include guard. Expects
//   ITEM_KIND: ITEM_DECAL (set 1) or ITEM_LIGHT (set 2), the sets the renderer binds them to;
//   BM_DIMS:   the technique's uniform struct (binding 0).
// Declares, with names of their own per kind (both kinds' gathers share one shading source):
//   BM(dims).g, BM(state)[], BM(masks)[] and BM_ITEM(b), the packed item of bit b;
//   BM_FLAT: 1 where the technique built no coarse masks (undefined: 0, the walk uses them).
#if ITEM_KIND == ITEM_DECAL
#define BM(name) bm_decal_##name
#define BM_SET 1
#define BM_MAPPED DECAL_BITS_MAPPED
#define BM_FLAT DECAL_BITS_FLAT
#else
#define BM(name) bm_light_##name
#define BM_SET 2
#define BM_MAPPED LIGHT_BITS_MAPPED
#define BM_FLAT LIGHT_BITS_FLAT
#endif

layout(std140, set = BM_SET, binding = 0) uniform BM(Dims) { BM_DIMS g; } BM(dims);
layout(std430, set = BM_SET, binding = 1) readonly buffer BM(State) { uint BM(state)[]; };
layout(std430, set = BM_SET, binding = 2) readonly buffer BM(Masks) { uint BM(masks)[]; };
#if BM_MAPPED  // bit b is item BM(map)[b] (the technique's `order` parameter)
layout(std430, set = BM_SET, binding = 4) readonly buffer BM(Map) { uint BM(map)[]; };
#define BM_ITEM(b) BM(map)[b]
#else          // bit b is packed item b
#define BM_ITEM(b) (b)
#endif
