"""The Vulkan context: one instance, device and queue, with the command pool, fence and pipeline
cache of its life; it creates buffers, images, samplers and command buffers, submits work and
releases whatever it created, in reverse order, when it is released.

This package (harness.gpu) is the only code that imports `vulkan`; everything above it sees
numpy arrays, Python names and GpuError messages. Device probing and creation live in device.py,
the resources in resources.py, command recording in commands.py; the dependency runs one way:
context -> commands -> resources.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

import numpy as np
import vulkan as vk

from .binding import call, lib
from .commands import Commands
from .device import create_device, create_instance, select_device
from .errors import UnsupportedError, ValidationError
from .resources import NUMPY_DTYPES, Buffer, Image, Resource, Sampler
from .validation import create_messenger, destroy_messenger, unwatch, watch


class Context(Resource):
    """One Vulkan instance + device + queue. Use as a context manager; every resource it creates
    is released with it (in reverse order) if not released earlier."""

    def __init__(self, device: str | None = None, validation: bool | None = None):
        if validation is None:
            validation = os.environ.get("DECALBENCH_VALIDATION", "") not in ("", "0")
        self.validation = validation
        self.validation_errors: list[str] = []
        self.validation_warnings: list[str] = []
        self._children: dict[int, Resource] = {}  # insertion-ordered: released in reverse
        self._messenger = None
        self._procs: dict[str, object] = {}
        # True from a submit until its fence is waited for: a stop (KeyboardInterrupt) raised as
        # vkQueueSubmit returns leaves the frame running, and destroying what it uses then
        # crashes the driver (vkDestroyPipeline under a running frame); see idle().
        self.in_flight = False
        self.instance = create_instance(self.validation)
        try:
            if self.validation:
                self._messenger = create_messenger(self.instance, self)
            self.physical, self.info = select_device(self.instance, device)
            self.memory_properties = vk.vkGetPhysicalDeviceMemoryProperties(self.physical)
            self._create_device()
        except Exception:
            self._destroy_instance()
            raise
        watch(self)

    def _create_device(self):
        self.device, self.queue_family, self.enabled_extensions = create_device(self.physical, self.info)
        self.queue = vk.vkGetDeviceQueue(self.device, self.queue_family, 0)
        self.command_pool = call("vkCreateCommandPool", vk.vkCreateCommandPool, self.device, vk.VkCommandPoolCreateInfo(
            flags=lib.VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT, queueFamilyIndex=self.queue_family), None)
        self.fence = vk.vkCreateFence(self.device, vk.VkFenceCreateInfo(), None)
        # One pipeline cache for the context's life: a sweep rebuilds the same pipelines for every
        # point and round, and a driver that compiles at creation (NVIDIA) then compiles each once.
        self.pipeline_cache = call("vkCreatePipelineCache", vk.vkCreatePipelineCache, self.device,
                                   vk.VkPipelineCacheCreateInfo(), None)

    def proc(self, name: str):
        """A device-level extension function (the package has no module attribute for them)."""
        if name not in self._procs:
            try:
                self._procs[name] = vk.vkGetDeviceProcAddr(self.device, name)
            except (vk.ProcedureNotFoundError, vk.ExtensionNotSupportedError):
                raise UnsupportedError(f"{name} is not available on {self.info.name}: its extension is not enabled")
        return self._procs[name]

    def require(self, *features: str):
        for f in features:
            reason = self.info.why_not(f)
            if reason:
                raise UnsupportedError(reason)

    # -- resources -----------------------------------------------------------------------------
    def _track(self, res: Resource) -> Resource:
        self._children[id(res)] = res
        return res

    @property
    def live_resources(self) -> int:
        """How many resources this context still holds (tests check it returns to its start)."""
        return len(self._children)

    def buffer(self, size: int, usage: int = 0, host_visible: bool = True) -> Buffer:
        usage |= (lib.VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | lib.VK_BUFFER_USAGE_TRANSFER_SRC_BIT
                  | lib.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
        return self._track(Buffer(self, size, usage, host_visible))

    def array_buffer(self, array: np.ndarray, usage: int = 0, host_visible: bool | None = None) -> Buffer:
        """A buffer holding `array`. host_visible None: static data goes to device-local memory
        through a staging copy on a discrete GPU (shaders then read VRAM, not PCIe), and stays
        host-visible (no copy) where all memory is the same (lavapipe, integrated GPUs)."""
        if host_visible is None:
            host_visible = self.info.device_type != "discrete-gpu"
        arr = np.ascontiguousarray(array)
        buf = self.buffer(arr.nbytes, usage, host_visible)
        if arr.nbytes:
            buf.write(arr)
        return buf

    def uniform_buffer(self, array: np.ndarray) -> Buffer:
        return self.array_buffer(array, lib.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)

    def image(self, width: int, height: int, fmt: str, usage: int | None = None, layers: int = 1,
              array: bool = False) -> Image:
        if usage is None:
            if fmt.startswith("d"):
                usage = lib.VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT | lib.VK_IMAGE_USAGE_SAMPLED_BIT
            else:
                usage = (lib.VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | lib.VK_IMAGE_USAGE_STORAGE_BIT
                         | lib.VK_IMAGE_USAGE_SAMPLED_BIT)
        return self._track(Image(self, width, height, fmt, usage, layers, array))

    def texture_array(self, texels: np.ndarray, fmt: str = "rgba8") -> Image:
        """An array texture from (layers, h, w, 4) floats in [0,1] (rgba8) or any floats (rgba16f)."""
        layers, h, w, _ = texels.shape
        img = self.image(w, h, fmt, lib.VK_IMAGE_USAGE_SAMPLED_BIT, layers=max(layers, 1), array=True)
        data = np.clip(texels, 0, 1) * 255 + 0.5 if fmt == "rgba8" else texels
        if layers:
            img.write(data.astype(NUMPY_DTYPES[fmt]))
        return img

    def sampler(self, linear: bool = True) -> Sampler:
        return self._track(Sampler(self, linear))

    def upload(self, buf: Buffer, arr: np.ndarray, offset: int = 0):
        staging = Buffer(self, arr.size, lib.VK_BUFFER_USAGE_TRANSFER_SRC_BIT, True)
        try:
            staging.write(arr)
            with self.one_shot() as cmd:
                cmd.copy_buffer(staging, buf, arr.size, dst_offset=offset)
        finally:
            staging.release()

    def download(self, buf: Buffer) -> np.ndarray:
        staging = Buffer(self, buf.size, lib.VK_BUFFER_USAGE_TRANSFER_DST_BIT, True)
        try:
            with self.one_shot() as cmd:
                cmd.copy_buffer(buf, staging, buf.size)
            return staging.bytes_.copy()
        finally:
            staging.release()

    # -- commands ------------------------------------------------------------------------------
    def commands(self) -> Commands:
        return self._track(Commands(self))

    @contextmanager
    def one_shot(self):
        """Record commands, submit them and wait, e.g. for uploads and one-off builds."""
        cmd = self.commands()
        try:
            cmd.begin(one_time=True)
            yield cmd
            cmd.end()
            self.submit(cmd)
        finally:
            cmd.release()

    def submit(self, cmd: Commands, wait: bool = True):
        self.in_flight = True  # before the call: a stop may be raised the moment it returns
        call("vkQueueSubmit", vk.vkQueueSubmit, self.queue, 1,
             [vk.VkSubmitInfo(commandBufferCount=1, pCommandBuffers=[cmd.handle])], self.fence)
        if wait:
            self.wait()

    def wait(self):
        call("vkWaitForFences", vk.vkWaitForFences, self.device, 1, [self.fence], vk.VK_TRUE, 2**63 - 1)
        vk.vkResetFences(self.device, 1, [self.fence])
        self.in_flight = False
        self.check_validation()

    def idle(self):
        """Wait until the device has finished all submitted work (a no-op when none is in flight).
        Resources call it before they are destroyed, so an error or a stop between a submit and
        its wait never frees what a running frame uses. vkDeviceWaitIdle, not the fence: after
        a stop it is not known whether the submit happened, and a fence never signalled would
        be waited for forever."""
        if not self.in_flight:
            return
        try:
            vk.vkDeviceWaitIdle(self.device)
            vk.vkResetFences(self.device, 1, [self.fence])
        except vk.VkError:  # a lost device runs nothing any more: nothing left to wait for
            pass
        self.in_flight = False

    def check_validation(self):
        """Raise ValidationError when the validation layer has reported errors (tests run with it on)."""
        if self.validation_errors:
            errors, self.validation_errors = self.validation_errors, []
            raise ValidationError(f"{len(errors)} validation error(s):\n" + "\n".join(errors[:5]))

    # -- tear-down -----------------------------------------------------------------------------
    def _destroy(self):
        vk.vkDeviceWaitIdle(self.device)
        self.in_flight = False
        for res in reversed(list(self._children.values())):
            res.release()
        self._children.clear()
        vk.vkDestroyFence(self.device, self.fence, None)
        vk.vkDestroyPipelineCache(self.device, self.pipeline_cache, None)
        vk.vkDestroyCommandPool(self.device, self.command_pool, None)
        vk.vkDestroyDevice(self.device, None)
        self._destroy_instance()
        unwatch(self)

    def _destroy_instance(self):
        if self._messenger is not None:
            destroy_messenger(self.instance, self._messenger)
            self._messenger = None
        vk.vkDestroyInstance(self.instance, None)
