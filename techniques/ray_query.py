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

Moving scenes (harness.scene.motion): each frame the host computes the frame's AABBs (layout
"aabb") or instance transforms ("instances") into the upload ring (dynamic_arrays), and param
`update` says how the structure follows: "rebuild" (a full build every frame, pass "build") or
"refit" (an update of the last build, VK_BUILD_ACCELERATION_STRUCTURE_MODE_UPDATE_KHR on a
structure built with ALLOW_UPDATE, pass "refit"; the one-instance TLAS over the BLAS is rebuilt
with it), with a full rebuild every `rebuild_every` frames (0: never). Every full build sorts the frame's
boxes by Morton code again (and uploads the new primitive -> decal map): lavapipe's builder
keeps input order, so a tree built in an old frame's order degrades as items move (measured with
2000 decals, 20 re-placed a frame, 160x90: the shading pass went from 9.0 to 69.7 ms over 200
frames, x7.7). A refit keeps the order of the last build, as it must (same primitives, same tree).
Decal param `sort = gpu` (layout aabb, update rebuild) does a moving frame's Morton sort on the
GPU instead (pass "sort": techniques/gpu_sort.py's radix sort of the host's codes, a gather of
the boxes into the BLAS input, the permutation copied into the map); same order, same results.

`ordered` blending is supported through a per-pixel k-buffer (param `k`) of the k topmost true
hits, sorted by packed index (= (layer, weight, index) order); pixels with more hits drop the
lowest ones and are counted (stats: kbuffer_overflow_pixels, kbuffer_dropped).
"""
from __future__ import annotations

import numpy as np

from harness.gpu.accel import (IDENTITY_3x4, MAX_CUSTOM_INDEX, aabb_blas, instance_records, instance_tlas,
                               morton_codes, morton_order)

from . import register
from .base import Param, Technique, TechniqueError
from .gpu_sort import GpuGather, GpuRadixSort
from harness.layout import DECAL_AXES

# Outward padding of every box: the shader's exact test runs in float32 on camera-relative data;
# the padded box is conservative so the true-overlap count equals the brute-force one exactly.
REL_PAD = 1e-4
ABS_PAD = 4e-7


def _padded(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, 6) float32 AABBs from float64 bounds, padded outward and rounded outward."""
    ext = np.maximum(hi - lo, 0.0)
    mag = np.maximum(np.abs(lo), np.abs(hi))
    pad = REL_PAD * ext + ABS_PAD * mag + 1e-7
    lo32 = np.nextafter((lo - pad).astype(np.float32), np.float32(-np.inf))
    hi32 = np.nextafter((hi + pad).astype(np.float32), np.float32(np.inf))
    return np.concatenate([lo32, hi32], axis=1).astype(np.float32)


UPDATES = ("rebuild", "refit")
UPDATE_PARAMS = {
    "update": Param("rebuild", "how the structures follow a moving scene each frame: rebuild (a full build) or "
                               "refit (an update of the last build: same tree, boxes moved)", choices=UPDATES),
    "rebuild_every": Param(0, "with update refit: a full rebuild every K frames (0: never)", low=0, high=1 << 20)}
VARIANT_BUILD, VARIANT_REFIT = 0, 1


class _RayQueryBase(Technique):
    requires = ("acceleration_structure", "ray_query")
    shading_paths = ("deferred", "forward", "visibility-buffer")
    glsl_extensions = ("GL_EXT_ray_query",)
    capabilities = {"reflections": True}  # the zero-length query works at any point, e.g. a reflection hit

    def _own(self, res):
        return self.frame.own(res)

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

    def _update_pass(self, build, refit):
        """The frame's structure pass: ("build", rebuild) or ("refit", refit) by the recorded variant."""
        return [("refit", refit)] if self.variant == VARIANT_REFIT else [("build", build)]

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


def _centre_codes(aabbs: np.ndarray) -> np.ndarray:
    """The 30-bit Morton codes of the boxes' centres (what lavapipe's builder needs sorted)."""
    return morton_codes(0.5 * (aabbs[:, :3].astype(np.float64) + aabbs[:, 3:].astype(np.float64)))


def _centre_order(aabbs: np.ndarray) -> np.ndarray:
    """The Morton order of the boxes' centres (stable: the GPU sort of _centre_codes gives the same)."""
    return np.argsort(_centre_codes(aabbs), kind="stable")


class _NullBlas:
    address = 0


@register
class RayQueryDecals(_RayQueryBase):
    name, kind = "ray-query", "decals"
    description = ("decal boxes in an acceleration structure, enumerated by a zero-length ray query at "
                   "each shading point (Hansen & Peters 2021)")
    blend_modes = ("layered-wboit", "ordered")
    gather_shader = "decals/ray_query.glsl"
    LAYOUTS = ("aabb", "instances")
    params = {"layout": Param("aabb", "aabb: one BLAS of decal AABBs (the poster's); instances: a unit-box "
                                      "BLAS instanced per decal with its own transform", choices=LAYOUTS),
              "k": Param(8, "k-buffer size of `ordered` blending (the k topmost true hits a pixel keeps)",
                         low=1, high=64),
              "aabb_scale": Param(1.0, "multiplies the decal AABBs' half sizes (layout aabb; 1 = tight; never "
                                       "below 1, so boxes stay conservative), for what-if checks", low=1, high=1e3),
              "sort": Param("host", "layout aabb, update rebuild: where a moving frame's boxes are put in Morton "
                                    "order: host (numpy argsort, sorted boxes uploaded) or gpu (codes and boxes "
                                    "uploaded as they are; a radix sort and a gather on the GPU, pass 'sort')",
                            choices=("host", "gpu")),
              **UPDATE_PARAMS}

    def __init__(self, frame, params=None):
        super().__init__(frame, params)
        ctx = self.ctx
        d = frame.packed_decals
        self.gpu_sort = self.p["sort"] == "gpu"
        if self.gpu_sort and (self.p["layout"] != "aabb" or self.refits):
            raise TechniqueError("decals/ray-query sort 'gpu' sorts the boxes of full builds: it needs layout 'aabb' "
                                 "and update 'rebuild'")
        n = len(d)
        self.n = n
        self.stats_buf = self._own(ctx.buffer(16))
        self.blas = self.tlas = None
        if n == 0:
            self.tlas = self._empty_tlas()
            self.map = self._own(ctx.buffer(16))
            return
        if self.p["layout"] == "aabb":
            aabbs = self._aabbs(frame.scene)
            self.blas, self.tlas, prim_map = self._aabb_structures(aabbs)
            self.map = self._own(ctx.array_buffer(prim_map))
            if self.gpu_sort:
                self._gpu_sort_setup(aabbs)
        else:
            limit = min(MAX_CUSTOM_INDEX + 1, int(ctx.info.limits.get("max_instance_count") or MAX_CUSTOM_INDEX + 1))
            if n > limit:
                raise TechniqueError(f"decals/ray-query layout 'instances': {n} decals exceed {limit} instances "
                                     f"(24-bit instanceCustomIndex / maxInstanceCount on {ctx.info.name}); "
                                     "use layout 'aabb'")
            e = 1.0 + REL_PAD
            self.blas = self._own(aabb_blas(ctx, np.array([[-e, -e, -e, e, e, e]], np.float32))).build_now()
            self.perm = morton_order(d["center"][:, :3].astype(np.float64))
            records = instance_records(self._transforms(d), self.blas, custom_index=self.perm)
            self.tlas = self._own(instance_tlas(ctx, records, allow_update=self.refits))
            if self.refits:
                self.tlas.build_now()
            self.map = self._own(ctx.buffer(16))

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
        self.sorter.keys.write(_centre_codes(aabbs).astype(np.uint32))

    def _record_gpu_sort(self, cmd):
        self.sorter.record(cmd)  # ends with a barrier
        self.gather.record(cmd)
        cmd.copy_buffer(self.sorter.values, self.map, self.n * 4)  # barriers around it

    def _aabbs(self, scene) -> np.ndarray:
        """Layout aabb: the padded, camera-relative AABBs in packed (blend) order."""
        order = self.frame.decal_order
        lo, hi = scene.decals.aabbs()
        scale = self.p["aabb_scale"]
        if scale != 1.0:
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * scale
            lo, hi = mid - half, mid + half
        cam = scene.camera.position
        return _padded(lo[order] - cam, hi[order] - cam)

    def _transforms(self, d: np.ndarray) -> np.ndarray:
        """Layout instances: (n, 3, 4) unit box -> decal box transforms in Morton order (self.perm)
        from packed decals: axes * half extents, camera-relative centre."""
        d = d[self.perm]
        m = np.zeros((len(d), 3, 4))
        m[:, :, :3] = np.stack([d[a][:, :3] * d[a][:, 3:4] for a in DECAL_AXES], axis=2)
        m[:, :, 3] = d["center"][:, :3]
        return m

    def dynamic_arrays(self, scene, packed_decals, packed_lights, frame):
        if self.n == 0:
            return []
        rebuilds = self.frame_variant(frame) == VARIANT_BUILD
        if self.gpu_sort:
            aabbs = self._aabbs(scene)
            return [(self.unsorted, aabbs), (self.sorter.keys, _centre_codes(aabbs).astype(np.uint32))]
        if self.p["layout"] == "aabb":
            aabbs = self._aabbs(scene)
            if rebuilds:
                self.perm = _centre_order(aabbs)
            return [(self.blas.input, aabbs[self.perm]), (self.map, self.perm.astype(np.uint32))]
        if rebuilds:
            self.perm = morton_order(packed_decals["center"][:, :3].astype(np.float64))
        return [(self.tlas.input, instance_records(self._transforms(packed_decals), self.blas, custom_index=self.perm))]

    def _record_build_tlas(self, cmd):
        self.tlas.record_build(cmd)

    def _record_refit_tlas(self, cmd):
        self.tlas.record_refit(cmd)

    def bindings(self):
        return [(0, "accel", self.tlas), (1, "storage_buffer", self.map), (2, "storage_buffer", self.stats_buf)]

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
    description = ("light bounding cubes in an acceleration structure, enumerated by a zero-length ray "
                   "query at each shading point (Hansen & Peters 2021)")
    falloffs = ("paper", "windowed")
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
        self.blas, self.tlas, prim_map = self._aabb_structures(self._aabbs(li))
        self.map = self._own(ctx.array_buffer(prim_map))

    @staticmethod
    def _aabbs(packed_lights: np.ndarray) -> np.ndarray:
        c = packed_lights["pos_radius"][:, :3].astype(np.float64)
        rad = packed_lights["pos_radius"][:, 3:4].astype(np.float64)
        return _padded(c - rad, c + rad)

    def dynamic_arrays(self, scene, packed_decals, packed_lights, frame):
        if self.n == 0:
            return []
        aabbs = self._aabbs(packed_lights)
        if self.frame_variant(frame) == VARIANT_BUILD:
            self.perm = _centre_order(aabbs)
        return [(self.blas.input, aabbs[self.perm]), (self.map, self.perm.astype(np.uint32))]

    def bindings(self):
        return [(0, "accel", self.tlas), (1, "storage_buffer", self.map)]

    def defines(self):
        return {"RQL_PAPER_CUBE": int(bool(self.p["paper_cube"]))}

    def passes_before_shading(self):
        return self._update_pass(self._record_build_both, self._record_refit_both) if self.n else []
