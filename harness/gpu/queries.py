"""GPU timestamp and pipeline-statistics queries."""
from __future__ import annotations

import numpy as np
import vulkan as vk

from .binding import call, ffi, lib
from .context import Context
from .errors import UnsupportedError
from .resources import Resource


class TimestampPool(Resource):
    """Named GPU timestamps. `read()` gives nanoseconds since the first timestamp, converted with
    timestampPeriod and masked with timestampValidBits."""

    def __init__(self, ctx: Context, capacity: int = 64):
        if ctx.info.timestamp_valid_bits == 0:
            raise UnsupportedError(f"{ctx.info.name} has no timestamp queries on its compute queue")
        self.ctx, self.capacity, self.labels = ctx, capacity, []
        # Timestamps follow a full barrier, so BOTTOM_OF_PIPE marks the end of the pass before.
        # lavapipe bins a timestamp into its next rasterizer scene, which runs only at the next
        # flush, after any compute dispatch recorded in between (measured: a shading dispatch's
        # time was booked to the G-buffer). A second timestamp right after flushes that scene.
        self.stage = lib.VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT
        self.flush_after = ctx.info.device_type == "cpu"
        if self.flush_after:
            capacity *= 2
            self.capacity = capacity
        self.handle = call("vkCreateQueryPool", vk.vkCreateQueryPool, ctx.device, vk.VkQueryPoolCreateInfo(
            queryType=lib.VK_QUERY_TYPE_TIMESTAMP, queryCount=capacity), None)
        ctx._track(self)

    def read(self, labels: list[str] | None = None) -> dict[str, float]:
        """`labels`: those of the command buffer that was submitted, where several command
        buffers write this pool (default: those of the last one recorded)."""
        labels = self.labels if labels is None else labels
        n = len(labels) * (2 if self.flush_after else 1)
        if n == 0:
            return {}
        data = ffi.new(f"uint64_t[{n}]")
        call("vkGetQueryPoolResults", vk.vkGetQueryPoolResults, self.ctx.device, self.handle, 0, n, 8 * n, data, 8,
             lib.VK_QUERY_RESULT_64_BIT | lib.VK_QUERY_RESULT_WAIT_BIT)
        ticks = np.frombuffer(ffi.buffer(data), dtype=np.uint64).copy()
        if self.flush_after:
            ticks = ticks[0::2]
        bits = self.ctx.info.timestamp_valid_bits
        if bits < 64:
            ticks &= np.uint64((1 << bits) - 1)
        ns = (ticks - ticks[0]).astype(np.float64) * self.ctx.info.timestamp_period_ns
        return dict(zip(labels, ns.tolist()))

    def _destroy(self):
        vk.vkDestroyQueryPool(self.ctx.device, self.handle, None)


STATISTICS = ("fragment_invocations", "compute_invocations")


class StatisticsPool(Resource):
    """Pipeline statistics (fragment and compute shader invocations) over a whole frame."""

    def __init__(self, ctx: Context):
        self.ctx, self.capacity, self.labels = ctx, 1, []
        flags = (lib.VK_QUERY_PIPELINE_STATISTIC_FRAGMENT_SHADER_INVOCATIONS_BIT
                 | lib.VK_QUERY_PIPELINE_STATISTIC_COMPUTE_SHADER_INVOCATIONS_BIT)
        self.handle = call("vkCreateQueryPool", vk.vkCreateQueryPool, ctx.device, vk.VkQueryPoolCreateInfo(
            queryType=lib.VK_QUERY_TYPE_PIPELINE_STATISTICS, queryCount=1, pipelineStatistics=flags), None)
        ctx._track(self)

    def read(self) -> dict[str, int]:
        data = ffi.new("uint64_t[2]")
        call("vkGetQueryPoolResults", vk.vkGetQueryPoolResults, self.ctx.device, self.handle, 0, 1, 16, data, 16,
             lib.VK_QUERY_RESULT_64_BIT | lib.VK_QUERY_RESULT_WAIT_BIT)
        return {"fragment_invocations": int(data[0]), "compute_invocations": int(data[1])}

    def _destroy(self):
        vk.vkDestroyQueryPool(self.ctx.device, self.handle, None)
