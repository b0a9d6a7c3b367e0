"""The host/GPU contract, declared once, here: the memory layouts the host writes and the shaders
read (numpy structured dtypes whose fields are the GLSL members, in order, by name, with their
std140 / std430 offsets), the binding numbers of set 0, the item-kind ids and the state headers'
word offsets. Each member carries its GLSL type and the comment the GLSL shows beside it.

The GLSL side is generated from these declarations into shaders/include/contract.glsl by
`python -m harness.gen_contract` (harness/gen_contract.py, which also gathers the ids, workgroup
sizes and constants declared in other modules); tests/test_layout.py fails while the committed
file is stale, and compares the compiled shaders' offsets, strides and bindings with the dtypes
here (what the compiler made of the generated text).

A vec4 member packs up to four values (e.g. `center`: xyz the centre, w the weight); which value
sits in which component is said in the member's comment."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

F4, U4 = "<f4", "<u4"
# GLSL type -> (numpy base, shape). Every member is 16 bytes or a multiple, so std140 and std430
# give the same offsets and a struct is its members back to back.
_TYPES = {"vec4": (F4, 4), "uvec4": (U4, 4), "mat4": (F4, (4, 4))}


@dataclass(frozen=True)
class Struct:
    """A GLSL struct: its name, what the comment above it says (lines split at \n), and its
    (member, type, comment)s. contract.glsl declares it; a shader's block holds it as its one
    member (`uniform FrameUniforms { FrameData frame; }`), so its members are written only here."""
    glsl: str
    doc: str
    members: tuple[tuple[str, str, str], ...]

    @property
    def dtype(self) -> np.dtype:
        return np.dtype([(name, *_TYPES[t]) for name, t, _ in self.members])


STRUCTS: dict[str, Struct] = {}


def _struct(glsl: str, *members: tuple[str, str, str], doc: str = "") -> np.dtype:
    STRUCTS[glsl] = s = Struct(glsl, doc, members)
    return s.dtype


# -- set 0: the frame (shaders/include/frame.glsl) ------------------------------------------------
# The frame's uniform block holds one FrameData (frame.glsl: `uniform FrameUniforms { FrameData
# frame; }`), so that its members are generated like every other struct's.
FRAME_UNIFORMS = _struct(
    "FrameData",
    ("view_proj", "mat4", "camera-relative world -> clip"),
    ("inv_view_proj", "mat4", "clip -> camera-relative world"),
    ("sun_dir", "vec4", "xyz towards the sun, w = ambient"),
    ("sun_color", "vec4", "rgb radiance, w = sky brightness"),
    ("counts", "uvec4", "decals, lights, width, height"),
    ("params", "vec4", "x = tau, y = angle fade on (1) / off (0), z = d^2 clamp, w unused"),
    doc="The frame's uniforms (set 0, binding 0).")
VERTEX = _struct("Vertex", ("pos_mat", "vec4", "xyz camera-relative, w = material id (bits)"),
                 ("normal", "vec4", "xyz the vertex normal"))
MATERIAL = _struct("Material", ("albedo_rough", "vec4", "rgb albedo, w = roughness"),
                   ("metal", "vec4", "x = metalness"))
DECAL = _struct(
    "Decal",
    ("center", "vec4", "xyz camera-relative centre, w = weight"),
    ("x", "vec4", "unit local axes in world; w = half extent along that axis"),
    ("y", "vec4", ""),
    ("z", "vec4", "projection axis (out of the decorated surface)"),
    ("info", "uvec4", "material, layer, original index, opacity (float bits)"),
    doc="Decals, sorted on the host by (layer, weight, index): buffer order is blend order.")
DECAL_MATERIAL = _struct("DecalMaterial", ("rough_metal", "vec4", "x = roughness, y = metalness"))
LIGHT = _struct("Light", ("pos_radius", "vec4", "xyz camera-relative, w = cut-off radius"),
                ("color_intensity", "vec4", "rgb colour, w = intensity"))

# The decal box's local axes: the members holding axis k (xyz) and its half extent (w).
DECAL_AXES = ("x", "y", "z")

# Bytes of one item as its buffer holds it: the storage-buffer limits of a device are in these.
DECAL_BYTES, LIGHT_BYTES, TRIANGLE_BYTES = DECAL.itemsize, LIGHT.itemsize, 3 * VERTEX.itemsize

# Set 0 as every pass declares it: binding -> (descriptor kind, the GLSL name: the block's type
# name for buffers, the variable's name for images, samplers and the acceleration structure).
# contract.glsl names each binding BINDING_<NAME> (binding_name()). Bindings 14-16 are declared
# only where used (the visibility buffer, reflections); 16 exists in the frame's layout only
# with reflections on.
FRAME_SET = {
    0: ("uniform_buffer", "FrameUniforms"), 1: ("storage_buffer", "Vertices"), 2: ("storage_buffer", "Materials"),
    3: ("storage_buffer", "Decals"), 4: ("storage_buffer", "DecalMaterials"), 5: ("sampled_image", "decal_albedo_tex"),
    6: ("sampled_image", "decal_normal_tex"), 7: ("storage_buffer", "Lights"), 8: ("storage_buffer", "Counters"),
    9: ("storage_image", "gb_albedo"), 10: ("storage_image", "gb_normal"), 11: ("storage_image", "gb_material"),
    12: ("storage_image", "gb_position"), 13: ("storage_image", "out_color"), 14: ("storage_image", "vb_id"),
    15: ("storage_image", "refl_mask"), 16: ("accel", "scene_accel"),
}
REFLECTION_BINDINGS = (16,)
# The formats of set 0's storage images (the GLSL name -> the format's GLSL and harness.gpu name):
# the host makes each image in it and contract.glsl names it FORMAT_<NAME> (format_name()) for the
# shaders' layout qualifiers. A storage image's format qualifier must match the image's.
FRAME_IMAGE_FORMATS = {
    "gb_albedo": "rgba16f", "gb_normal": "rgba16f", "gb_material": "rgba16f", "gb_position": "rgba32f",
    "out_color": "rgba32f", "vb_id": "r32ui", "refl_mask": "r32ui",
}


def binding_name(glsl_name: str) -> str:
    """The GLSL macro of a set-0 binding: FrameUniforms -> BINDING_FRAME_UNIFORMS, gb_albedo ->
    BINDING_GB_ALBEDO."""
    return "BINDING_" + _snake(glsl_name)


def format_name(glsl_name: str) -> str:
    """The GLSL macro of a set-0 storage image's format: gb_albedo -> FORMAT_GB_ALBEDO."""
    return "FORMAT_" + _snake(glsl_name)


def _snake(glsl_name: str) -> str:
    return "".join("_" + c if c.isupper() and i else c for i, c in enumerate(glsl_name)).upper()


# The ITEM_KIND define of the passes that run over decals or lights (ITEM_DECAL, ITEM_LIGHT).
ITEM_KINDS = {"decals": 0, "lights": 1}

# -- the techniques' uniform blocks and state headers --------------------------------------------
IG_DIMS = _struct("IgDims", ("dims", "uvec4", "res, words, coarse_words, items"),
                  doc="implicit-grid (shaders/implicit_grid_common.glsl)")
ZB_DIMS = _struct(
    "ZbDims",
    ("grid", "uvec4", "tiles_x, tiles_y, tile size in pixels, bins"),
    ("sizes", "uvec4", "words, coarse_words, items, num_tiles"),
    ("fwd_near", "vec4", "xyz: camera forward (row 2 of the view rotation), w: near"),
    ("far_", "vec4", "x: far"),
    doc="z-binning (shaders/zbinning_common.glsl)")
CLUSTER_GRID = _struct(
    "ClusterGrid",
    ("fwd_near", "vec4", "xyz: camera forward (row 2 of the view rotation), w: near"),
    ("slicing", "vec4", "x: far, y: S / log(far / near), z: log(near), w: unused"),
    ("dims", "uvec4", "tiles_x, tiles_y, slices S, tile size in pixels"),
    ("cap", "uvec4", "x: capacity per cluster, y: number of clusters, z: longest list the\n"
                     "per-invocation insertion sort handles (clustered_sort.comp)"),
    doc="clustered (shaders/clustered_common.glsl)")
TILED_GRID = _struct(
    "TiledGrid",
    ("fwd", "vec4", "xyz: camera forward (row 2 of the view rotation); w: 1 where a light's cut-off\n"
                    "is the paper's cube of half-size r, 0 where it is the windowed sphere"),
    ("dims", "uvec4", "tiles_x, tiles_y, tile size in pixels, capacity per tile"),
    doc="tiled (shaders/tiled_common.glsl)")
SORT_PARAMS = _struct(
    "SortParams",
    ("params", "uvec4", "x: shift of this pass's digit, y: number of keys, z: tiles (workgroups of\n"
                        "the histogram and scatter passes), w: 1 = the values in are the indices\n"
                        "(the first pass: the permutation starts as the identity, never uploaded)"),
    doc="The radix sort's push constants (shaders/radix_sort_common.glsl)")
GATHER_PARAMS = _struct("GatherParams", ("params", "uvec4", "x: records, y: uint32 words a record, zw: unused"),
                        doc="The record gather's push constants (shaders/gather_records.comp)")
# The motion pass (shaders/motion.comp, harness/render/gpu_motion.py): its push constants, the one
# record the host writes per frame, the table of the frames' angles, and one record per moving
# item written once at set-up; with re-placement, one record per decal slot and one per placement
# (the slots' own, then the pool's).
MOTION_PARAMS = _struct(
    "MotionParams",
    ("params", "uvec4", "x: items (REPLACE: the decal slots n), y: n mod P, z: P (the pool's size), w unused"),
    doc="The motion pass's push constants (shaders/motion.comp)")
MOTION_FRAME = _struct(
    "MotionFrame",
    ("frame", "uvec4", "x the frame's row of MotionTurns, y b, z (n a) mod P, w 1 where a >= 1 (every\n"
                       "slot re-placed)"),
    doc="The one record the host writes per frame. Re-placement: frame f has made E = f k\n"
        "re-placements, E = a n + b with 0 <= b < n; slot i's latest is event e = i + n a (i < b) or\n"
        "i + n (a - 1) (i >= b), none where that is negative.")
MOTION_TURN = _struct(
    "MotionTurn", ("circle", "vec4", "x cos(w) - 1, y sin(w), z cos(spin), w sin(spin)"),
    doc="The frames' angles, one row per frame of a period of the motion, written once at set-up\n"
        "(w = 2 pi frame / TURN_FRAMES, spin = SPIN_TURNS w).")
MOTION_ITEM = _struct(
    "MotionItem",
    ("base_hi", "vec4", "xyz camera-relative position at frame 0 rounded to float32, w = circle radius"),
    ("base_lo", "vec4", "xyz what that rounding left (float64 - float32, as float32), w = cos(phase)"),
    ("x", "vec4", "xyz the circle's first axis (a decal's local x at frame 0), w = sin(phase)"),
    ("y", "vec4", "xyz the circle's second axis (a decal's local y), w = the packed slot (uint bits)"),
    doc="One moving item, written once at set-up (motion.comp without REPLACE).")
MOTION_SLOT = _struct(
    "MotionSlot",
    ("phase", "vec4", "x cos(phase), y sin(phase), z 1 where the slot moves (else 0), w the decal's\n"
                      "scene index (uint bits)"),
    doc="One decal slot (the packed index), written once at set-up (motion.comp with REPLACE).")
MOTION_PLACEMENT = _struct(
    "MotionPlacement",
    ("base_hi", "vec4", "xyz camera-relative centre rounded to float32, w = circle radius (travel x half size)"),
    ("base_lo", "vec4", "xyz what that rounding left (float64 - float32, as float32), w unused"),
    ("x", "vec4", "xyz local x axis, w its half extent (as Decal.x)"),
    ("y", "vec4", "as Decal.y"),
    ("z", "vec4", "as Decal.z"),
    doc="One placement: the n slots' own (frame 0, in packed order), then the pool's P.")
AS_BOX_PARAMS = _struct(
    "AsBoxParams",
    ("pads", "vec4", "xyz the padding (pad_box: relative, distance, floor), w the decal half-size scale"),
    ("params", "uvec4", "x: items, yz: the BLAS device address (low, high word; LAYOUT 1), w unused"),
    doc="Push constants of the acceleration-structure techniques' build input on the GPU\n"
        "(shaders/as_boxes.comp, techniques/as_boxes.py)")


@dataclass(frozen=True)
class StateHeader:
    """The uints before the per-row word ranges of a bitmask technique's state buffer: field f
    (its comment says what its words hold) starts at the uint contract.glsl's #define
    <prefix>_<F> names; the ranges start at <prefix>_RANGES, the header's end. keys: float_key()s
    of the bounds reduction, atomicMin targets."""
    prefix: str
    fields: tuple[tuple[str, str, int, str], ...]  # (name, numpy base, uints, comment)
    ranges: str  # the comment of <prefix>_RANGES

    @property
    def dtype(self) -> np.dtype:
        return np.dtype([(name, base, n) for name, base, n, _ in self.fields])


IG_STATE = StateHeader("IG", (
    ("keys", U4, 8, "[0..2]: float_key(min lo), [3..5]: float_key(-max hi), per axis"),
    ("origin", F4, 4, "[8..10]: floatBits of the grid's low corner"),
    ("scale", F4, 4, "[12..14]: floatBits of cells per unit"),
    ("top", F4, 4, "[16..18]: floatBits of the grid's high corner"),
    ("spare", U4, 4, "")), "[24 + 2 row]: first non-zero word, [24 + 2 row + 1]: ~last non-zero word")
ZB_STATE = StateHeader("ZB", (
    ("keys", U4, 4, "[0]: float_key(min depth), [1]: float_key(-max depth) of the visible items"),
    ("depth", F4, 4, "[4]: floatBits of the first bin's depth, [5]: of the last bin's end, [6]: bins per unit")),
    "[8 + 2 row]: first non-zero word, [8 + 2 row + 1]: ~last non-zero word")
IG_STATE_HEADER, ZB_STATE_HEADER = IG_STATE.dtype, ZB_STATE.dtype
STATE_HEADERS = {h.prefix: h for h in (IG_STATE, ZB_STATE)}

# GLSL struct name -> its dtype: what tests/test_layout.py compares with the SPIR-V.
GLSL_STRUCTS = {name: s.dtype for name, s in STRUCTS.items()}


def words(dtype: np.dtype) -> int:
    """The 4-byte words of one record: the length of a header in a uint[] buffer."""
    return dtype.itemsize // 4
