"""A stable GPU radix sort of uint32 keys with their permutation, for passes that want items in
key order (Morton order before an acceleration-structure build) without a trip to the host.

LSD radix sort, 4 bits a pass (shaders/radix_sort_common.glsl says how each pass works): per
pass a histogram per tile of 256 keys, one exclusive scan of all the tiles' histograms, a stable
scatter. The passes ping-pong between two key/value buffer pairs; an odd number of passes ends
with a copy, so the result is always in `keys` / `values`. The count is fixed at construction
(a moving scene's pools keep their size), so `record` writes the same commands every time and
a frame's command buffer records them once.

    sort = GpuRadixSort(ctx, n)             # owns its buffers and pipelines; release() frees them
    sort.keys                               # a device buffer: write keys here (or copy into it)
    sort.record(cmd)                        # values become the stable argsort of keys, keys sorted
    sort.sort(np_keys) -> (sorted, perm)    # one-shot: upload, run, read back (tests, tools)
"""
from __future__ import annotations

import numpy as np

from harness import gpu

from harness.layout import GATHER_PARAMS, SORT_PARAMS

RADIX_BITS = 4
TILE = 256  # RADIX_SORT_WG of the shaders: keys per workgroup
GATHER_GROUP = 64  # local_size_x of shaders/gather_records.comp
MAX_KEYS = 65535 * TILE  # one dispatch of tiles
SHADERS = ("radix_histogram.comp", "radix_scan.comp", "radix_scatter.comp", "gather_records.comp")


class GpuRadixSort:
    """Sorts `count` uint32 keys in place on the GPU and leaves their stable argsort in `values`
    (values[k] = the index the k-th smallest key had; equal keys keep index order).
    key_bits: how many low bits of the keys take part (the rest must be zero, e.g. 30 for
    10-bit-per-axis Morton codes); fewer bits, fewer passes."""

    def __init__(self, ctx, count: int, key_bits: int = 32):
        if not 1 <= key_bits <= 32:
            raise ValueError(f"key_bits {key_bits}: must be 1..32")
        if count < 0 or count > MAX_KEYS:
            raise ValueError(f"radix sort of {count} keys: at most {MAX_KEYS} (one dispatch of tiles)")
        self.ctx, self.count, self.key_bits = ctx, int(count), key_bits
        self.tiles = (self.count + TILE - 1) // TILE
        self.passes = (key_bits + RADIX_BITS - 1) // RADIX_BITS
        self._owned: list = []
        words = max(self.count, 1) * 4
        own = self._own
        self.keys, self.values = own(ctx.buffer(words, host_visible=False)), own(ctx.buffer(words, host_visible=False))
        self._keys_b = own(ctx.buffer(words, host_visible=False))
        self._values_b = own(ctx.buffer(words, host_visible=False))
        self._hist = own(ctx.buffer(max(self.tiles, 1) * (1 << RADIX_BITS) * 4, host_visible=False))
        spvs = {name: gpu.compile_file(name) for name in SHADERS[:3]}
        self._layout = own(gpu.SetLayout.declared(ctx, "radix sort", spvs, 0))
        a, b = (self.keys, self.values), (self._keys_b, self._values_b)
        # [0]: a -> b, [1]: b -> a; pass p reads the pair p % 2 left
        self._groups = [own(gpu.BindGroup(self._layout, {"KeysIn": src[0], "ValuesIn": src[1], "KeysOut": dst[0],
                                                         "ValuesOut": dst[1], "Histograms": self._hist}))
                        for src, dst in ((a, b), (b, a))]
        self._pipelines = [own(gpu.ComputePipeline(ctx, spv, [self._layout], push_bytes=SORT_PARAMS.itemsize))
                           for spv in spvs.values()]
        self._push = []
        for p in range(self.passes):
            params = np.zeros(1, SORT_PARAMS)
            params["params"] = (RADIX_BITS * p, self.count, self.tiles, int(p == 0))
            self._push.append(params)

    def _own(self, res):
        self._owned.append(res)
        return res

    def record(self, cmd, identity: bool = True):
        """Record the sort of `keys` into `cmd` (barriers included, before and after).
        identity: the permutation starts as 0..count-1 (`values` need not be written); False
        sorts the values already in `values` along with their keys."""
        if self.count == 0:
            return
        hist, scan, scatter = self._pipelines
        cmd.barrier()
        for p, params in enumerate(self._push):
            group = self._groups[p % 2]
            if not identity:
                params = params.copy()
                params["params"][:, 3] = 0
            for pipeline, groups in ((hist, self.tiles), (scan, 1), (scatter, self.tiles)):
                cmd.bind(pipeline, [group])
                cmd.push(pipeline, params)
                cmd.dispatch(groups)
                cmd.barrier()
        if self.passes % 2:  # the last pass wrote the second pair
            cmd.copy_buffer(self._keys_b, self.keys, self.count * 4)
            cmd.copy_buffer(self._values_b, self.values, self.count * 4)

    def sort(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One-shot: upload `keys`, sort, wait; returns (sorted keys, permutation) as uint32."""
        keys = np.ascontiguousarray(keys, dtype=np.uint32)
        if keys.shape != (self.count,):
            raise ValueError(f"{keys.shape[0] if keys.ndim else 0} keys for a sort of {self.count}")
        if self.count == 0:
            return keys.copy(), np.zeros(0, np.uint32)
        self.keys.write(keys)
        with self.ctx.one_shot() as cmd:
            self.record(cmd)
        return self.keys.read(np.uint32, self.count), self.values.read(np.uint32, self.count)

    def release(self):
        for res in reversed(self._owned):
            res.release()
        self._owned = []


class GpuGather:
    """dst[k] = src[perm[k]] for `count` records of `words` uint32s (shaders/gather_records.comp):
    reorders records by a permutation the sort left on the device."""

    def __init__(self, ctx, perm, src, dst, count: int, words: int):
        self.count = int(count)
        spv = gpu.compile_file(SHADERS[3])
        self._layout, self._group = gpu.declared_group(ctx, "record gather", {SHADERS[3]: spv}, 0,
                                                       {"Permutation": perm, "Records": src, "Gathered": dst})
        self._pipeline = gpu.ComputePipeline(ctx, spv, [self._layout], push_bytes=GATHER_PARAMS.itemsize)
        self._params = np.zeros(1, GATHER_PARAMS)
        self._params["params"] = (self.count, words, 0, 0)

    def record(self, cmd):
        if self.count:
            cmd.bind(self._pipeline, [self._group])
            cmd.push(self._pipeline, self._params)
            cmd.dispatch((self.count + GATHER_GROUP - 1) // GATHER_GROUP)

    def release(self):
        for res in (self._pipeline, self._group, self._layout):
            res.release()
