"""The memory layouts the host writes and the shaders read, declared once on the host side as
numpy structured dtypes whose fields are the GLSL members, in order, by name, with their std140 /
std430 offsets. The GLSL declarations (shaders/include/frame.glsl, the techniques' *_common.glsl)
stay the readable ones, with a comment per member; tests/test_layout.py compiles the shaders and
compares every dtype here with the offsets, array strides, bindings and descriptor kinds of the
SPIR-V (harness.gpu.reflect), and the state-header fields with the #defines that index them. A
change on one side alone fails there.

A vec4 member packs up to four values (e.g. `center`: xyz the centre, w the weight); which value
sits in which component is said in the GLSL comment of the member, not again here."""
from __future__ import annotations

import numpy as np

F4, U4 = "<f4", "<u4"


def _struct(*members: tuple) -> np.dtype:
    """A dtype of (name, base, shape) members laid out back to back, as every struct here is:
    all members are 16-byte vec4/uvec4/mat4 (or arrays of 4-byte words sized in vec4s), so std140
    and std430 give the same offsets."""
    return np.dtype(list(members))


def _vec4(name: str, base: str = F4) -> tuple:
    return (name, base, 4)


# -- set 0: the frame (shaders/include/frame.glsl) ------------------------------------------------
FRAME_UNIFORMS = _struct(("view_proj", F4, (4, 4)), ("inv_view_proj", F4, (4, 4)), _vec4("sun_dir"),
                         _vec4("sun_color"), _vec4("counts", U4), _vec4("params"))
VERTEX = _struct(_vec4("pos_mat"), _vec4("normal"))
MATERIAL = _struct(_vec4("albedo_rough"), _vec4("metal"))
DECAL = _struct(_vec4("center"), _vec4("x"), _vec4("y"), _vec4("z"), _vec4("info", U4))
DECAL_MATERIAL = _struct(_vec4("rough_metal"))
LIGHT = _struct(_vec4("pos_radius"), _vec4("color_intensity"))

# The decal box's local axes: the members holding axis k (xyz) and its half extent (w).
DECAL_AXES = ("x", "y", "z")

# Bytes of one item as its buffer holds it: the storage-buffer limits of a device are in these.
DECAL_BYTES, LIGHT_BYTES, TRIANGLE_BYTES = DECAL.itemsize, LIGHT.itemsize, 3 * VERTEX.itemsize

# Set 0 as every pass declares it: binding -> (descriptor kind, the GLSL name: the block's type
# name for buffers, the variable's name for images, samplers and the acceleration structure).
# Bindings 14-16 are declared only where used (the visibility buffer, reflections); 16 exists in
# the frame's layout only with reflections on.
FRAME_SET = {
    0: ("uniform_buffer", "FrameUniforms"), 1: ("storage_buffer", "Vertices"), 2: ("storage_buffer", "Materials"),
    3: ("storage_buffer", "Decals"), 4: ("storage_buffer", "DecalMaterials"), 5: ("sampled_image", "decal_albedo_tex"),
    6: ("sampled_image", "decal_normal_tex"), 7: ("storage_buffer", "Lights"), 8: ("storage_buffer", "Counters"),
    9: ("storage_image", "gb_albedo"), 10: ("storage_image", "gb_normal"), 11: ("storage_image", "gb_material"),
    12: ("storage_image", "gb_position"), 13: ("storage_image", "out_color"), 14: ("storage_image", "vb_id"),
    15: ("storage_image", "refl_mask"), 16: ("accel", "scene_accel"),
}
REFLECTION_BINDINGS = (16,)

# -- the techniques' uniform blocks and state headers --------------------------------------------
IG_DIMS = _struct(_vec4("dims", U4))  # shaders/implicit_grid_common.glsl
ZB_DIMS = _struct(_vec4("grid", U4), _vec4("sizes", U4), _vec4("fwd_near"), _vec4("far_"))  # zbinning_common
CLUSTER_GRID = _struct(_vec4("fwd_near"), _vec4("slicing"), _vec4("dims", U4), _vec4("cap", U4))  # clustered_common
SORT_PARAMS = _struct(_vec4("params", U4))  # the radix sort's push constants: shaders/radix_sort_common.glsl
GATHER_PARAMS = _struct(_vec4("params", U4))  # push constants of shaders/gather_records.comp
# The motion pass (shaders/motion.comp, harness/render/gpu_motion.py): its push constants, the one
# record the host writes per frame, the table of the frames' angles, and one record per moving
# item written once at set-up; with re-placement, one record per decal slot and one per placement
# (the slots' own, then the pool's).
MOTION_PARAMS = _struct(_vec4("params", U4))
MOTION_FRAME = _struct(_vec4("frame", U4))
MOTION_TURN = _struct(_vec4("circle"))
MOTION_ITEM = _struct(_vec4("base_hi"), _vec4("base_lo"), _vec4("x"), _vec4("y"))
MOTION_SLOT = _struct(_vec4("phase"))
MOTION_PLACEMENT = _struct(_vec4("base_hi"), _vec4("base_lo"), _vec4("x"), _vec4("y"), _vec4("z"))
# Push constants of the acceleration-structure techniques' build input on the GPU
# (shaders/as_boxes.comp, techniques/as_boxes.py).
AS_BOX_PARAMS = _struct(_vec4("pads"), _vec4("params", U4))

# The uints before the per-row word ranges of a bitmask technique's state buffer. Field f sits
# at the uint the shaders' #define <PREFIX>_<F> names, and the ranges start at <PREFIX>_RANGES =
# the header's end. keys: float_key()s of the bounds reduction, atomicMin targets.
IG_STATE_HEADER = _struct(("keys", U4, 8), ("origin", F4, 4), ("scale", F4, 4), ("top", F4, 4), ("spare", U4, 4))
ZB_STATE_HEADER = _struct(("keys", U4, 4), ("depth", F4, 4))

# GLSL struct name -> its dtype: what tests/test_layout.py compares with the SPIR-V.
GLSL_STRUCTS = {"FrameUniforms": FRAME_UNIFORMS, "Vertex": VERTEX, "Material": MATERIAL, "Decal": DECAL,
                "DecalMaterial": DECAL_MATERIAL, "Light": LIGHT, "IgDims": IG_DIMS, "ZbDims": ZB_DIMS,
                "ClusterGrid": CLUSTER_GRID, "SortParams": SORT_PARAMS,
                "GatherParams": GATHER_PARAMS, "MotionParams": MOTION_PARAMS, "MotionFrame": MOTION_FRAME,
                "MotionTurn": MOTION_TURN, "MotionItem": MOTION_ITEM, "MotionSlot": MOTION_SLOT,
                "MotionPlacement": MOTION_PLACEMENT, "AsBoxParams": AS_BOX_PARAMS}
# #define prefix and GLSL file of each state header.
STATE_HEADERS = {"IG": (IG_STATE_HEADER, "implicit_grid_common.glsl"),
                 "ZB": (ZB_STATE_HEADER, "zbinning_common.glsl")}


def words(dtype: np.dtype) -> int:
    """The 4-byte words of one record: the length of a header in a uint[] buffer."""
    return dtype.itemsize // 4
