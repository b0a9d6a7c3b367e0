"""Command buffers: recorded once, re-submitted every frame (Python stays off the hot path).

A Commands object belongs to the Context that made it (`ctx.commands()`), whose device and
command pool it uses; it does not import the context module (the context imports this one).
"""
from __future__ import annotations

import vulkan as vk

import numpy as np

from .binding import call, ffi, lib
from .resources import Buffer, Image, Resource

_ALL = lib.VK_PIPELINE_STAGE_ALL_COMMANDS_BIT
_RW = lib.VK_ACCESS_MEMORY_READ_BIT | lib.VK_ACCESS_MEMORY_WRITE_BIT


class Commands(Resource):
    """One primary command buffer of the context's pool, with recording helpers per pass kind."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.handle = call("vkAllocateCommandBuffers", vk.vkAllocateCommandBuffers, ctx.device,
                           vk.VkCommandBufferAllocateInfo(commandPool=ctx.command_pool,
                                                          level=lib.VK_COMMAND_BUFFER_LEVEL_PRIMARY,
                                                          commandBufferCount=1))[0]
        self.keep = []  # Python objects a recorded command refers to (pipelines, groups, pools)

    def begin(self, one_time: bool = False):
        flags = lib.VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT if one_time else 0
        vk.vkBeginCommandBuffer(self.handle, vk.VkCommandBufferBeginInfo(flags=flags))
        return self

    def end(self):
        call("vkEndCommandBuffer", vk.vkEndCommandBuffer, self.handle)

    # -- synchronisation -------------------------------------------------------------------------
    def barrier(self):
        """A full memory barrier between passes: coarse, but passes here are few and large."""
        mb = vk.VkMemoryBarrier(srcAccessMask=_RW, dstAccessMask=_RW)
        vk.vkCmdPipelineBarrier(self.handle, _ALL, _ALL, 0, 1, [mb], 0, None, 0, None)

    def to_general(self, image: Image):
        b = vk.VkImageMemoryBarrier(srcAccessMask=0, dstAccessMask=_RW, oldLayout=lib.VK_IMAGE_LAYOUT_UNDEFINED,
                                    newLayout=lib.VK_IMAGE_LAYOUT_GENERAL,
                                    srcQueueFamilyIndex=0xFFFFFFFF,
                                    dstQueueFamilyIndex=0xFFFFFFFF,
                                    image=image.handle, subresourceRange=image.range(barrier=True))
        vk.vkCmdPipelineBarrier(self.handle, lib.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, _ALL, 0, 0, None, 0, None, 1, [b])

    # -- transfers -------------------------------------------------------------------------------
    def _image_region(self, image: Image, buffer_offset: int = 0):
        return vk.VkBufferImageCopy(
            bufferOffset=buffer_offset, bufferRowLength=0, bufferImageHeight=0,
            imageSubresource=vk.VkImageSubresourceLayers(aspectMask=image.aspect, mipLevel=0, baseArrayLayer=0,
                                                         layerCount=image.layers),
            imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
            imageExtent=vk.VkExtent3D(width=image.width, height=image.height, depth=1))

    def copy_image_to_buffer(self, image: Image, buf: Buffer):
        self.barrier()
        vk.vkCmdCopyImageToBuffer(self.handle, image.handle, lib.VK_IMAGE_LAYOUT_GENERAL, buf.handle, 1,
                                  [self._image_region(image)])
        self.barrier()

    def copy_buffer_to_image(self, buf: Buffer, image: Image):
        self.barrier()
        vk.vkCmdCopyBufferToImage(self.handle, buf.handle, image.handle, lib.VK_IMAGE_LAYOUT_GENERAL, 1,
                                  [self._image_region(image)])
        self.barrier()

    def copy_buffer(self, src: Buffer, dst: Buffer, size: int, src_offset: int = 0, dst_offset: int = 0):
        if size == 0:
            return
        self.barrier()
        vk.vkCmdCopyBuffer(self.handle, src.handle, dst.handle, 1,
                           [vk.VkBufferCopy(srcOffset=src_offset, dstOffset=dst_offset, size=size)])
        self.barrier()

    def fill(self, buf: Buffer, value: int = 0):
        """Fill a whole buffer with a 32-bit value (e.g. to reset counters each frame)."""
        vk.vkCmdFillBuffer(self.handle, buf.handle, 0, buf.alloc_size, value)

    def clear_color(self, image: Image, rgba=(0.0, 0.0, 0.0, 0.0)):
        if image.fmt in ("r32ui", "rg32ui"):
            value = vk.VkClearColorValue(uint32=[int(c) for c in rgba])
        else:
            value = vk.VkClearColorValue(float32=list(rgba))
        vk.vkCmdClearColorImage(self.handle, image.handle, lib.VK_IMAGE_LAYOUT_GENERAL, value, 1, [image.range()])

    # -- pipelines -------------------------------------------------------------------------------
    def bind(self, pipeline, groups=()):
        """Bind a compute, graphics or ray-tracing pipeline and its descriptor sets (set i = groups[i])."""
        self.keep.append((pipeline, tuple(groups)))
        vk.vkCmdBindPipeline(self.handle, pipeline.bind_point, pipeline.handle)
        sets = [g.handle for g in groups]
        if sets:
            vk.vkCmdBindDescriptorSets(self.handle, pipeline.bind_point, pipeline.layout, 0, len(sets), sets, 0, None)

    def push(self, pipeline, data: np.ndarray):
        """Push constants for the bound `pipeline` (its layout's one range, every stage): the bytes
        are copied into the command buffer now, so one recording can push different values
        between dispatches."""
        arr = np.ascontiguousarray(data)
        vk.vkCmdPushConstants(self.handle, pipeline.layout, lib.VK_SHADER_STAGE_ALL, 0, arr.nbytes,
                              ffi.from_buffer(arr))

    def dispatch(self, x: int, y: int = 1, z: int = 1):
        if x and y and z:
            vk.vkCmdDispatch(self.handle, int(x), int(y), int(z))

    def begin_rendering(self, width: int, height: int, colors: list[Image], depth: Image | None = None,
                        clear_colors=None, clear_depth: float | None = 1.0):
        """Dynamic rendering into GENERAL-layout attachments. clear_colors None = load."""
        atts = []
        for i, img in enumerate(colors):
            clear = None if clear_colors is None else clear_colors[i]
            atts.append(vk.VkRenderingAttachmentInfo(
                imageView=img.view, imageLayout=lib.VK_IMAGE_LAYOUT_GENERAL,
                resolveMode=lib.VK_RESOLVE_MODE_NONE,
                loadOp=lib.VK_ATTACHMENT_LOAD_OP_LOAD if clear is None else lib.VK_ATTACHMENT_LOAD_OP_CLEAR,
                storeOp=lib.VK_ATTACHMENT_STORE_OP_STORE,
                clearValue=vk.VkClearValue(color=vk.VkClearColorValue(float32=list(clear or (0, 0, 0, 0))))))
        depth_att = None
        if depth is not None:
            depth_att = vk.VkRenderingAttachmentInfo(
                imageView=depth.view, imageLayout=lib.VK_IMAGE_LAYOUT_GENERAL, resolveMode=lib.VK_RESOLVE_MODE_NONE,
                loadOp=lib.VK_ATTACHMENT_LOAD_OP_LOAD if clear_depth is None else lib.VK_ATTACHMENT_LOAD_OP_CLEAR,
                storeOp=lib.VK_ATTACHMENT_STORE_OP_STORE,
                clearValue=vk.VkClearValue(depthStencil=vk.VkClearDepthStencilValue(depth=clear_depth or 0.0,
                                                                                     stencil=0)))
        info = vk.VkRenderingInfo(
            sType=lib.VK_STRUCTURE_TYPE_RENDERING_INFO,
            renderArea=vk.VkRect2D(offset=vk.VkOffset2D(x=0, y=0), extent=vk.VkExtent2D(width=width, height=height)),
            layerCount=1, colorAttachmentCount=len(atts), pColorAttachments=atts or None,
            pDepthAttachment=depth_att)
        vk.vkCmdBeginRendering(self.handle, info)
        vk.vkCmdSetViewport(self.handle, 0, 1, [vk.VkViewport(x=0, y=0, width=width, height=height,
                                                              minDepth=0.0, maxDepth=1.0)])
        vk.vkCmdSetScissor(self.handle, 0, 1, [vk.VkRect2D(offset=vk.VkOffset2D(x=0, y=0),
                                                           extent=vk.VkExtent2D(width=width, height=height))])

    def end_rendering(self):
        vk.vkCmdEndRendering(self.handle)

    def draw(self, vertex_count: int, instance_count: int = 1):
        if vertex_count and instance_count:
            vk.vkCmdDraw(self.handle, int(vertex_count), int(instance_count), 0, 0)

    # -- queries ---------------------------------------------------------------------------------
    def reset_queries(self, pool):
        self.keep.append(pool)
        vk.vkCmdResetQueryPool(self.handle, pool.handle, 0, pool.capacity)
        pool.labels.clear()

    def timestamp(self, pool, label: str):
        """Write a GPU timestamp once all earlier work has finished; `label` names the event."""
        step = 2 if pool.flush_after else 1
        slot = len(pool.labels) * step
        if slot + step > pool.capacity:
            raise ValueError(f"timestamp pool full ({pool.capacity}) at {label!r}")
        vk.vkCmdWriteTimestamp(self.handle, pool.stage, pool.handle, slot)
        if pool.flush_after:
            vk.vkCmdWriteTimestamp(self.handle, pool.stage, pool.handle, slot + 1)
        pool.labels.append(label)

    def begin_statistics(self, pool):
        self.keep.append(pool)
        vk.vkCmdResetQueryPool(self.handle, pool.handle, 0, 1)
        vk.vkCmdBeginQuery(self.handle, pool.handle, 0, 0)

    def end_statistics(self, pool):
        vk.vkCmdEndQuery(self.handle, pool.handle, 0)

    def _destroy(self):
        vk.vkFreeCommandBuffers(self.ctx.device, self.ctx.command_pool, 1, [self.handle])
        self.keep.clear()
