"""What a context creates and owns: the Resource base (released once, deterministically, with
its context if not before), buffers with their own memory, 2D (array) images and samplers, and
the memory-type choice behind them.

Each resource holds `ctx`, the Context that created it, and uses only what it offers (device,
memory properties, one_shot / upload / download); it never imports the context module, so the
dependency runs one way: context -> commands -> resources.
"""
from __future__ import annotations

import numpy as np
import vulkan as vk

from .binding import BUFFER_USAGE_SHADER_DEVICE_ADDRESS, MEMORY_ALLOCATE_DEVICE_ADDRESS, call, error_name, ffi, lib
from .errors import GpuError, remedy


def allocate_memory(ctx, req, want: int, prefer: int = 0, device_address: bool = False, what: str = "memory"):
    """Device memory for `req` (VkMemoryRequirements) of a type with all `want` flags, preferring
    types with the `prefer` flags."""
    mp = ctx.memory_properties
    candidates = [i for i in range(mp.memoryTypeCount)
                  if req.memoryTypeBits & (1 << i) and mp.memoryTypes[i].propertyFlags & want == want]
    if not candidates:
        raise GpuError(f"no memory type for {what} (flags {want:#x})")
    candidates.sort(key=lambda i: 0 if mp.memoryTypes[i].propertyFlags & prefer == prefer else 1)
    flags = vk.VkMemoryAllocateFlagsInfo(flags=MEMORY_ALLOCATE_DEVICE_ADDRESS) if device_address else None
    last = None
    for t in candidates:  # fall back to the next type when a heap is full (e.g. a small BAR heap)
        try:
            return vk.vkAllocateMemory(ctx.device, vk.VkMemoryAllocateInfo(
                pNext=ffi.addressof(flags) if flags is not None else None,
                allocationSize=req.size, memoryTypeIndex=t), None)
        except (vk.VkErrorOutOfDeviceMemory, vk.VkErrorOutOfHostMemory) as exc:
            last = exc
    code = error_name(last)
    raise GpuError(f"allocating {req.size / 2**20:.1f} MiB for {what} failed with {code}: {remedy(code)}")


class Resource:
    """Base of everything the context creates: released once, deterministically."""
    _released = False

    def release(self):
        if not self._released:
            owner = getattr(self, "ctx", None)
            if owner is not None and owner is not self and getattr(owner, "in_flight", False):
                owner.idle()  # never destroy what a frame still running may use
            self._released = True
            self._destroy()
            if owner is not None and owner is not self:
                owner._children.pop(id(self), None)

    def _destroy(self):  # pragma: no cover - overridden
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


class Buffer(Resource):
    """A VkBuffer with its own memory. Host-visible buffers are persistently mapped as `bytes_`.
    A zero-sized buffer is backed by a 16-byte placeholder so that no zero size reaches Vulkan."""

    def __init__(self, ctx, size: int, usage: int, host_visible: bool):
        self.ctx, self.size = ctx, int(size)
        self.alloc_size = max(16, (self.size + 15) // 16 * 16)
        dev = ctx.device
        if ctx.info.has("buffer_device_address"):
            usage |= BUFFER_USAGE_SHADER_DEVICE_ADDRESS
        self.usage = usage
        self.handle = call("vkCreateBuffer", vk.vkCreateBuffer, dev, vk.VkBufferCreateInfo(
            size=self.alloc_size, usage=usage, sharingMode=lib.VK_SHARING_MODE_EXCLUSIVE), None)
        req = vk.vkGetBufferMemoryRequirements(dev, self.handle)
        want = (lib.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | lib.VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) if host_visible \
            else lib.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT
        self.memory = allocate_memory(ctx, req, want, prefer=lib.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT,
                                      device_address=bool(usage & BUFFER_USAGE_SHADER_DEVICE_ADDRESS),
                                      what=f"a {self.size}-byte buffer")
        call("vkBindBufferMemory", vk.vkBindBufferMemory, dev, self.handle, self.memory, 0)
        self.bytes_ = None
        if host_visible:
            ptr = call("vkMapMemory", vk.vkMapMemory, dev, self.memory, 0, self.alloc_size, 0)
            self.bytes_ = np.frombuffer(ptr, dtype=np.uint8, count=self.alloc_size)
        self.address = 0
        if usage & BUFFER_USAGE_SHADER_DEVICE_ADDRESS:
            info = vk.VkBufferDeviceAddressInfo(sType=lib.VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO,
                                                buffer=self.handle)
            self.address = int(lib.vkGetBufferDeviceAddress(dev, ffi.addressof(info)))

    def write(self, data, offset: int = 0):
        arr = np.ascontiguousarray(data).view(np.uint8).reshape(-1)
        if offset + arr.size > self.size:
            raise GpuError(f"write of {arr.size} bytes at {offset} overflows a {self.size}-byte buffer")
        if self.bytes_ is None:
            self.ctx.upload(self, arr, offset)
        else:
            self.bytes_[offset:offset + arr.size] = arr

    def read(self, dtype=np.uint8, count: int | None = None, offset: int = 0) -> np.ndarray:
        """A copy of the buffer's contents as `dtype` (waits for nothing: call after a submit)."""
        src = self.bytes_ if self.bytes_ is not None else self.ctx.download(self)
        itemsize = np.dtype(dtype).itemsize
        n = (self.size - offset) // itemsize if count is None else count
        return src[offset:offset + n * itemsize].view(dtype).copy()

    def _destroy(self):
        dev = self.ctx.device
        if self.bytes_ is not None:
            self.bytes_ = None
            vk.vkUnmapMemory(dev, self.memory)
        vk.vkDestroyBuffer(dev, self.handle, None)
        vk.vkFreeMemory(dev, self.memory, None)


FORMATS = {
    "rgba8": lib.VK_FORMAT_R8G8B8A8_UNORM,
    "rgba16f": lib.VK_FORMAT_R16G16B16A16_SFLOAT,
    "rgba32f": lib.VK_FORMAT_R32G32B32A32_SFLOAT,
    "r32ui": lib.VK_FORMAT_R32_UINT,
    "rg32ui": lib.VK_FORMAT_R32G32_UINT,
    "d32": lib.VK_FORMAT_D32_SFLOAT,
    "d24s8": lib.VK_FORMAT_D24_UNORM_S8_UINT,
    "d16": lib.VK_FORMAT_D16_UNORM,
}
_TEXEL_BYTES = {"rgba8": 4, "rgba16f": 8, "rgba32f": 16, "r32ui": 4, "rg32ui": 8, "d32": 4, "d24s8": 4, "d16": 2}
NUMPY_DTYPES = {"rgba8": np.uint8, "rgba16f": np.float16, "rgba32f": np.float32, "r32ui": np.uint32,
                "rg32ui": np.uint32, "d32": np.float32, "d24s8": np.uint32, "d16": np.uint16}
# d24s8 reads back its depth aspect as one uint32 a texel (24-bit depth in the low bits).
_CHANNELS = {"rgba8": 4, "rgba16f": 4, "rgba32f": 4, "r32ui": 1, "rg32ui": 2, "d32": 1, "d24s8": 1, "d16": 1}


class Image(Resource):
    """A 2D (array) image in device memory, kept in VK_IMAGE_LAYOUT_GENERAL for its whole life so
    that passes can use it as attachment, storage and sampled image without layout bookkeeping."""

    def __init__(self, ctx, width: int, height: int, fmt: str, usage: int, layers: int = 1,
                 array: bool = False):
        if width < 1 or height < 1:
            raise GpuError(f"image size {width}x{height}: must be at least 1x1")
        self.ctx, self.width, self.height, self.fmt, self.layers = ctx, int(width), int(height), fmt, int(layers)
        self.is_depth = fmt.startswith("d")
        dev = ctx.device
        self.handle = call("vkCreateImage", vk.vkCreateImage, dev, vk.VkImageCreateInfo(
            imageType=lib.VK_IMAGE_TYPE_2D, format=FORMATS[fmt],
            extent=vk.VkExtent3D(width=self.width, height=self.height, depth=1), mipLevels=1,
            arrayLayers=self.layers, samples=lib.VK_SAMPLE_COUNT_1_BIT, tiling=lib.VK_IMAGE_TILING_OPTIMAL,
            usage=usage | lib.VK_IMAGE_USAGE_TRANSFER_SRC_BIT | lib.VK_IMAGE_USAGE_TRANSFER_DST_BIT,
            sharingMode=lib.VK_SHARING_MODE_EXCLUSIVE, initialLayout=lib.VK_IMAGE_LAYOUT_UNDEFINED), None)
        req = vk.vkGetImageMemoryRequirements(dev, self.handle)
        self.memory = allocate_memory(ctx, req, lib.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT,
                                      what=f"a {width}x{height} {fmt} image")
        # lavapipe (and some drivers) commit the memory only here: its out-of-memory comes from the bind
        call(f"binding {req.size / 2**20:.0f} MiB to a {width}x{height} {fmt} image", vk.vkBindImageMemory,
             dev, self.handle, self.memory, 0)
        self.aspect = lib.VK_IMAGE_ASPECT_DEPTH_BIT if self.is_depth else lib.VK_IMAGE_ASPECT_COLOR_BIT
        # Layout transitions of a depth/stencil format must name both aspects; views and copies
        # use the depth aspect alone.
        self.barrier_aspect = self.aspect | (lib.VK_IMAGE_ASPECT_STENCIL_BIT if fmt == "d24s8" else 0)
        self.view = call("vkCreateImageView", vk.vkCreateImageView, dev, vk.VkImageViewCreateInfo(
            image=self.handle,
            # An array texture keeps an array view even with one layer: shaders sample it as one.
            viewType=lib.VK_IMAGE_VIEW_TYPE_2D_ARRAY if (array or self.layers > 1) else lib.VK_IMAGE_VIEW_TYPE_2D,
            format=FORMATS[fmt], subresourceRange=self.range()), None)
        with ctx.one_shot() as cmd:
            cmd.to_general(self)

    def range(self, barrier: bool = False):
        return vk.VkImageSubresourceRange(aspectMask=self.barrier_aspect if barrier else self.aspect,
                                          baseMipLevel=0, levelCount=1, baseArrayLayer=0, layerCount=self.layers)

    @property
    def nbytes(self) -> int:
        return self.width * self.height * self.layers * _TEXEL_BYTES[self.fmt]

    def read(self) -> np.ndarray:
        """Copy the image to a numpy array (layers, height, width, channels) or (h, w, c)."""
        staging = self.ctx.buffer(self.nbytes, host_visible=True)
        try:
            with self.ctx.one_shot() as cmd:
                cmd.copy_image_to_buffer(self, staging)
            arr = staging.read(NUMPY_DTYPES[self.fmt]).reshape(self.layers, self.height, self.width,
                                                            _CHANNELS[self.fmt])
        finally:
            staging.release()
        return arr if self.layers > 1 else arr[0]

    def write(self, data: np.ndarray):
        arr = np.ascontiguousarray(data, dtype=NUMPY_DTYPES[self.fmt])
        if arr.nbytes != self.nbytes:
            raise GpuError(f"image upload of {arr.nbytes} bytes into a {self.nbytes}-byte {self.fmt} image")
        staging = self.ctx.buffer(self.nbytes, host_visible=True)
        try:
            staging.write(arr)
            with self.ctx.one_shot() as cmd:
                cmd.copy_buffer_to_image(staging, self)
        finally:
            staging.release()

    def _destroy(self):
        dev = self.ctx.device
        vk.vkDestroyImageView(dev, self.view, None)
        vk.vkDestroyImage(dev, self.handle, None)
        vk.vkFreeMemory(dev, self.memory, None)


class Sampler(Resource):
    """A clamp-to-edge sampler without mipmaps, linear or nearest."""

    def __init__(self, ctx, linear: bool = True):
        self.ctx = ctx
        filt = lib.VK_FILTER_LINEAR if linear else lib.VK_FILTER_NEAREST
        clamp = lib.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE
        self.handle = call("vkCreateSampler", vk.vkCreateSampler, ctx.device, vk.VkSamplerCreateInfo(
            magFilter=filt, minFilter=filt, mipmapMode=lib.VK_SAMPLER_MIPMAP_MODE_NEAREST,
            addressModeU=clamp, addressModeV=clamp, addressModeW=clamp, maxLod=0.0), None)

    def _destroy(self):
        vk.vkDestroySampler(self.ctx.device, self.handle, None)
