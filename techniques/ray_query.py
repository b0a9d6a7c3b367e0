"""ray-query: decals and lights found through an acceleration structure and an inline ray query
(Hansen & Peters, "Ray-traced decals and lights", i3D 2021 poster).

At every shading point a zero-length ray query (origin p, tmin 0, tmax 1e-30) enumerates every
box that contains p: each candidate is counted, tested exactly (decal_eval / light_inside) and,
when it really overlaps, blended (layered-wboit, order independent) or lit.

Decal layouts (param `layout`):
  "aabb" (the paper's): one BLAS of one geometry holding every decal's world AABB, one TLAS with
      one instance. lavapipe's builder keeps input order, so the AABBs are sorted by the Morton
      code of their centres and a buffer maps primitive index -> packed decal index.
  "instances": a shared unit-box BLAS instanced once per decal with the decal's own 3x4
      transform (axes * half extents, camera-relative centre), so traversal tests the oriented
      box itself; instanceCustomIndex = packed decal index (24 bits).
The structures are rebuilt every frame in the "build" pass (frame/decals/build,
frame/lights/build), so their cost is measured. With zero decals or lights nothing is built per
frame: an empty TLAS keeps the descriptor valid and the shader returns before traversing.

Boxes, instance transforms and the Morton code that orders them: techniques/as_boxes.py (one
float32 formula each, the same in shaders/include/as_boxes.glsl).

Moving scenes (harness.scene.motion): param `update` says how the structure follows: "rebuild"
(a full build every frame, pass "build") or "refit" (an update of the last build,
VK_BUILD_ACCELERATION_STRUCTURE_MODE_UPDATE_KHR on a structure built with ALLOW_UPDATE, pass
"refit"; the one-instance TLAS over the BLAS is rebuilt with it), with a full rebuild every
`rebuild_every` frames (0: never). Every full build sorts the frame's boxes by Morton code again
(and rewrites the primitive -> decal map): lavapipe's builder keeps input order, so a tree built
in an old frame's order degrades as items move (measured with 2000 decals, 20 re-placed a frame,
160x90: the shading pass went from 9.0 to 69.7 ms over 200 frames, x7.7). A refit keeps the
order of the last build, as it must (same primitives, same tree).
Where the frame's build input comes from follows the frame's motion (FrameConfig.motion):
  "host": the host computes the frame's AABBs (layout "aabb") or instance records ("instances")
      into the upload ring (dynamic_arrays). Decal param `sort = gpu` (layout aabb, update
      rebuild) does the Morton sort on the GPU instead (pass "sort": techniques/gpu_sort.py's
      radix sort of the host's codes, a gather of the boxes into the BLAS input, the permutation
      copied into the map); same order, same results.
  "gpu": the motion pass moved the packed arrays on the GPU and the host writes nothing per item:
      pass "boxes" (techniques/as_boxes.py GpuBoxes) writes the records straight into the
      buffer the build reads, in the order of the last build; a rebuild frame first computes the
      Morton codes on the GPU and radix-sorts them (pass "sort"), which gives the new order.
      The same bits as the host path: same structures, counters and images (tests/
      test_gpu_boxes.py). `sort` has nothing to choose there: nothing of the frame is on the host.

`ordered` blending is supported through a per-pixel k-buffer (param `k`) of the k topmost true
hits, sorted by packed index (= (layer, weight, index) order); pixels with more hits drop the
lowest ones and are counted (stats: kbuffer_overflow_pixels, kbuffer_dropped).
"""
from __future__ import annotations

import numpy as np

from harness.constants import BOUNDED_FALLOFFS
from harness.gpu.accel import IDENTITY_3x4, MAX_CUSTOM_INDEX, aabb_blas, instance_records, instance_tlas

from . import register
from .as_boxes import (GpuBoxes, box_centres, decal_boxes, decal_transforms, light_boxes, morton_codes32,
                       morton_order)
from .base import Param, Refusal, Technique, setting
from .gpu_sort import MAX_KEYS, GpuGather, GpuRadixSort

# Outward padding of every box: the shader's exact test runs in float32 on camera-relative data;
# the padded box is conservative so the true-overlap count equals the brute-force one exactly.
# Relative to the box's size, relative to its distance from the camera, and a floor.
REL_PAD = 1e-4
ABS_PAD = 4e-7
PAD_FLOOR = 1e-7
PADS = (REL_PAD, ABS_PAD, PAD_FLOOR)


UPDATES = ("rebuild", "refit")
UPDATE_PARAMS = {
    "update": Param("rebuild", "how the structures follow a moving scene each frame: rebuild (a full build) or "
                               "refit (an update of the last build: same tree, boxes moved)", choices=UPDATES),
    "rebuild_every": Param(0, "with update refit: a full rebuild every K frames (0: never)", low=0, high=1 << 20)}
# The k-buffer of `ordered` decal blending (shaders/include/kbuffer.glsl), for every technique that uses it.
KBUFFER_PARAM = Param(8, "k-buffer size of `ordered` blending (the k topmost true hits a pixel keeps)", low=1, high=64)
VARIANT_BUILD, VARIANT_REFIT = 0, 1


class RebuildOrRefit:
    """Which frames of a technique with UPDATE_PARAMS rebuild and which refit (the renderer records
    a frame of each variant): everything rebuilds without items or with update 'rebuild'."""

    @property
    def refits(self) -> bool:
        return self.p["update"] == "refit"

    def variants(self):
        if not self.refits or self.n == 0:
            return (VARIANT_BUILD,)
        return (VARIANT_BUILD, VARIANT_REFIT) if self.p["rebuild_every"] else (VARIANT_REFIT,)

    def frame_variant(self, frame):
        if not self.refits or self.n == 0:
            return VARIANT_BUILD
        k = self.p["rebuild_every"]
        return VARIANT_BUILD if k and frame % k == 0 else VARIANT_REFIT


class _RayQueryBase(RebuildOrRefit, Technique):
    requires = ("acceleration_structure", "ray_query")
    shading_paths = ("deferred", "forward", "visibility-buffer")
    glsl_extensions = ("GL_EXT_ray_query",)
    capabilities = {"reflections": True}  # the zero-length query works at any point, e.g. a reflection hit
    boxes = None  # GpuBoxes when the GPU moves the items (motion = "gpu")

    # The prefix of its gather's GLSL names (decals/ray_query.glsl: rqd_accel, RqdMap, RqdStats).
    glsl_prefix = ""

    def _own(self, res):
        return self.frame.own(res)

    def bindings(self):
        return {f"{self.glsl_prefix}_accel": self.tlas, f"{self.glsl_prefix.capitalize()}Map": self.map}

    @property
    def gpu_motion(self) -> bool:
        """The frame's items move on the GPU: the build input is made there too (GpuBoxes)."""
        return self.frame.cfg.motion == "gpu" and self.frame.scene.motion is not None

    @staticmethod
    def moves_on_gpu(config, scene) -> bool | None:
        """gpu_motion before the frame exists; None where the scene is not known."""
        if setting(config, "motion") != "gpu":
            return False
        return None if scene is None else scene.moving

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        n = scene.items(cls.kind) if scene is not None else 0
        builds = params["update"] == "rebuild" or params["rebuild_every"] > 0
        on_gpu = cls.moves_on_gpu(config, scene)
        # a radix sort of the boxes runs on the GPU where the GPU moves them (on build frames) or sort 'gpu' asks
        sorts_on_gpu = (on_gpu and builds) or (params.get("sort") == "gpu" and on_gpu is False)
        if sorts_on_gpu and n > MAX_KEYS:
            return Refusal(f"{cls.kind}/{cls.name}: {n} {cls.kind} are more keys than the GPU radix sort takes "
                           f"({MAX_KEYS}, one dispatch of tiles); use motion 'host' or fewer {cls.kind}")
        return None

    def _update_pass(self, build, refit):
        """The frame's structure passes by the recorded variant: ("build", rebuild) or ("refit",
        refit), after the GPU's build input ("sort" on rebuilds, "boxes") where the GPU moves the items."""
        if self.variant == VARIANT_REFIT:
            return ([("boxes", self.boxes.record_records)] if self.boxes else []) + [("refit", refit)]
        if self.boxes:
            return [("sort", self.boxes.record_sort), ("boxes", self.boxes.record_records), ("build", build)]
        return [("build", build)]

    def _gpu_boxes(self, kind: str, layout: str, records, order, scale: float = 1.0, blas_address: int = 0):
        self.boxes = GpuBoxes(self.frame, self.owner, kind, layout, records, order, self.n, PADS,
                              sorts=VARIANT_BUILD in self.variants(), scale=scale, blas_address=blas_address)

    def _empty_tlas(self):
        """A valid, built, empty TLAS for the descriptor when there is nothing to find."""
        tlas = self._own(instance_tlas(self.ctx, instance_records(np.zeros((0, 3, 4), np.float32), _NullBlas)))
        return tlas.build_now()

    def _aabb_structures(self, aabbs: np.ndarray):
        """Morton-sort the AABBs; returns (blas, tlas, map) with map[primitive] = packed index.
        With update refit the BLAS allows updates and is built now (a refit updates a build)."""
        perm = self.perm = _centre_order(aabbs)
        blas = self._own(aabb_blas(self.ctx, aabbs[perm], allow_update=self.refits))
        tlas = self._own(instance_tlas(self.ctx, instance_records(IDENTITY_3x4, blas, [0])))
        if self.refits:
            blas.build_now()
        return blas, tlas, perm.astype(np.uint32)

    def _record_build_both(self, cmd):
        self.blas.record_build(cmd)
        cmd.barrier()
        self.tlas.record_build(cmd)

    def _record_refit_both(self, cmd):
        self.blas.record_refit(cmd)
        cmd.barrier()
        self.tlas.record_build(cmd)  # one instance: its bounds follow the refit BLAS

    def _host_aabbs(self, aabbs: np.ndarray, frame: int) -> list:
        """Layout aabb, motion host: the frame's boxes in build order and the map, through the ring."""
        if self.frame_variant(frame) == VARIANT_BUILD:
            self.perm = _centre_order(aabbs)
        return [(self.blas.input, aabbs[self.perm]), (self.map, self.perm.astype(np.uint32))]


def _centre_codes(aabbs: np.ndarray) -> np.ndarray:
    """The 30-bit Morton codes of the boxes' centres (what lavapipe's builder needs sorted)."""
    return morton_codes32(box_centres(aabbs))


def _centre_order(aabbs: np.ndarray) -> np.ndarray:
    """The Morton order of the boxes' centres (stable: the GPU sort of _centre_codes gives the same)."""
    return np.argsort(_centre_codes(aabbs), kind="stable")


def instance_limit(device_info) -> int:
    """The most instances one TLAS of the device holds that a 24-bit custom index can number."""
    return min(MAX_CUSTOM_INDEX + 1, int(device_info.limits.get("max_instance_count") or MAX_CUSTOM_INDEX + 1))


class _NullBlas:
    address = 0


@register
class RayQueryDecals(_RayQueryBase):
    name, kind = "ray-query", "decals"
    glsl_prefix = "rqd"
    description = ("decal boxes in an acceleration structure, enumerated by a zero-length ray query at "
                   "each shading point (Hansen & Peters 2021)")
    blend_modes = ("layered-wboit", "ordered")
    gather_shader = "decals/ray_query.glsl"
    LAYOUTS = ("aabb", "instances")
    params = {"layout": Param("aabb", "aabb: one BLAS of decal AABBs (the poster's); instances: a unit-box "
                                      "BLAS instanced per decal with its own transform", choices=LAYOUTS),
              "k": KBUFFER_PARAM,
              "aabb_scale": Param(1.0, "multiplies the decal AABBs' half sizes (layout aabb; 1 = tight; never "
                                       "below 1, so boxes stay conservative), for what-if checks", low=1, high=1e3),
              "sort": Param("host", "motion host, layout aabb, update rebuild: where a moving frame's boxes are put "
                                    "in Morton order: host (numpy argsort, sorted boxes uploaded) or gpu (codes and "
                                    "boxes uploaded as they are; a radix sort and a gather on the GPU, pass 'sort'). "
                                    "With motion gpu the boxes, codes and sort are the GPU's anyway",
                            choices=("host", "gpu")),
              **UPDATE_PARAMS}

    @classmethod
    def refuses(cls, params, config, device_info, scene):
        gpu_sort = params["sort"] == "gpu" and cls.moves_on_gpu(config, scene) is False
        if gpu_sort and (params["layout"] != "aabb" or params["update"] == "refit"):
            return Refusal(f"decals/{cls.name} sort 'gpu' sorts the boxes of full builds: it needs layout 'aabb' "
                           "and update 'rebuild'")
        if params["layout"] == "instances" and device_info is not None and scene is not None:
            limit = instance_limit(device_info)
            if scene.decals > limit:
                return Refusal(f"decals/{cls.name} layout 'instances': {scene.decals} decals exceed {limit} instances "
                               f"(24-bit instanceCustomIndex / maxInstanceCount on {device_info.name}); "
                               "use layout 'aabb'")
        return super().refuses(params, config, device_info, scene)

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        ctx = self.ctx
        d = frame.packed_decals
        self.gpu_sort = self.p["sort"] == "gpu" and not self.gpu_motion
        n = len(d)
        self.n = n
        self.stats_buf = self._own(ctx.buffer(16))
        self.blas = self.tlas = None
        if n == 0:
            self.tlas = self._empty_tlas()
            self.map = self._own(ctx.buffer(16))
            return
        if self.p["layout"] == "aabb":
            aabbs = self._aabbs(d)
            self.blas, self.tlas, prim_map = self._aabb_structures(aabbs)
            self.map = self._own(ctx.array_buffer(prim_map))
            if self.gpu_motion:
                self._gpu_boxes("decals", "aabb", self.blas.input, self.map, scale=self.p["aabb_scale"])
            elif self.gpu_sort:
                self._gpu_sort_setup(aabbs)
        else:
            e = 1.0 + REL_PAD
            self.blas = self._own(aabb_blas(ctx, np.array([[-e, -e, -e, e, e, e]], np.float32))).build_now()
            self.perm = morton_order(d["center"][:, :3])
            records = instance_records(decal_transforms(d[self.perm]), self.blas, custom_index=self.perm)
            self.tlas = self._own(instance_tlas(ctx, records, allow_update=self.refits))
            if self.refits:
                self.tlas.build_now()
            self.map = self._own(ctx.buffer(16))
            if self.gpu_motion:  # the instance order lives on the device: record j instances decal order[j]
                order = self._own(ctx.array_buffer(self.perm.astype(np.uint32)))
                self._gpu_boxes("decals", "instances", self.tlas.input, order, blas_address=self.blas.address)

    def _gpu_sort_setup(self, aabbs: np.ndarray):
        """Sort 'gpu': the frame's boxes in packed order and their codes live on the device; every
        frame the "sort" pass orders the codes (the permutation is the primitive -> decal map) and
        gathers the boxes into the BLAS input in that order. Filled from the set-up frame, so a
        static scene's frames sort (the same result) as well."""
        n = self.n
        self.sorter = self._own(GpuRadixSort(self.ctx, n, key_bits=30))
        self.unsorted = self._own(self.ctx.buffer(aabbs.nbytes, host_visible=False))
        self.gather = self._own(GpuGather(self.ctx, self.sorter.values, self.unsorted, self.blas.input, n,
                                          aabbs.shape[1]))
        self.unsorted.write(aabbs)
        self.sorter.keys.write(_centre_codes(aabbs))

    def _record_gpu_sort(self, cmd):
        self.sorter.record(cmd)  # ends with a barrier
        self.gather.record(cmd)
        cmd.copy_buffer(self.sorter.values, self.map, self.n * 4)  # barriers around it

    def _aabbs(self, packed_decals: np.ndarray) -> np.ndarray:
        """Layout aabb: the padded, camera-relative AABBs in packed (blend) order."""
        return decal_boxes(packed_decals, PADS, self.p["aabb_scale"])

    def dynamic_arrays(self, scene, packed_decals, packed_lights, frame):
        if self.n == 0 or self.gpu_motion:
            return []
        if self.gpu_sort:
            aabbs = self._aabbs(packed_decals)
            return [(self.unsorted, aabbs), (self.sorter.keys, _centre_codes(aabbs))]
        if self.p["layout"] == "aabb":
            return self._host_aabbs(self._aabbs(packed_decals), frame)
        if self.frame_variant(frame) == VARIANT_BUILD:
            self.perm = morton_order(packed_decals["center"][:, :3])
        transforms = decal_transforms(packed_decals[self.perm])
        return [(self.tlas.input, instance_records(transforms, self.blas, custom_index=self.perm))]

    def _record_build_tlas(self, cmd):
        self.tlas.record_build(cmd)

    def _record_refit_tlas(self, cmd):
        self.tlas.record_refit(cmd)

    def bindings(self):
        return {**super().bindings(), f"{self.glsl_prefix.capitalize()}Stats": self.stats_buf}

    def defines(self):
        return {"RQD_LAYOUT": self.LAYOUTS.index(self.p["layout"]), "RQD_K": int(self.p["k"])}

    def record_reset(self, cmd):
        cmd.fill(self.stats_buf, 0)

    def passes_before_shading(self):
        if self.n == 0:
            return []
        if self.gpu_sort:
            return [("sort", self._record_gpu_sort), ("build", self._record_build_both)]
        if self.p["layout"] == "aabb":
            return self._update_pass(self._record_build_both, self._record_refit_both)
        return self._update_pass(self._record_build_tlas, self._record_refit_tlas)

    def stats(self):
        if self.frame.cfg.blend != "ordered":
            return {}
        s = self.stats_buf.read(np.uint32, 2)
        return {"kbuffer_overflow_pixels": int(s[0]), "kbuffer_dropped": int(s[1])}


@register
class RayQueryLights(_RayQueryBase):
    name, kind = "ray-query", "lights"
    glsl_prefix = "rql"
    description = ("light bounding cubes in an acceleration structure, enumerated by a zero-length ray "
                   "query at each shading point (Hansen & Peters 2021)")
    falloffs = BOUNDED_FALLOFFS
    gather_shader = "lights/ray_query.glsl"
    params = {"paper_cube": Param(False, "test the paper's light cube (half size r) instead of the exact "
                                         "cut-off sphere: the poster's rule, more candidates"),
              **UPDATE_PARAMS}

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        ctx = self.ctx
        li = frame.packed_lights
        self.n = len(li)
        self.blas = self.tlas = None
        if self.n == 0:
            self.tlas = self._empty_tlas()
            self.map = self._own(ctx.buffer(16))
            return
        self.blas, self.tlas, prim_map = self._aabb_structures(light_boxes(li, PADS))
        self.map = self._own(ctx.array_buffer(prim_map))
        if self.gpu_motion:
            self._gpu_boxes("lights", "aabb", self.blas.input, self.map)

    def dynamic_arrays(self, scene, packed_decals, packed_lights, frame):
        if self.n == 0 or self.gpu_motion:
            return []
        return self._host_aabbs(light_boxes(packed_lights, PADS), frame)


    def defines(self):
        return {"RQL_PAPER_CUBE": int(bool(self.p["paper_cube"]))}

    def passes_before_shading(self):
        return self._update_pass(self._record_build_both, self._record_refit_both) if self.n else []
