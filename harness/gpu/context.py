"""The Vulkan context: instance, device selection, feature probing, memory, buffers, images,
command recording and submission. This package (harness.gpu) is the only code that imports
`vulkan`; everything above it sees numpy arrays, Python names and GpuError messages.

Facts this file relies on (see shared/design/vulkan-stack.md): the `vulkan` package's own VK_*
constants are wrong for some extension values, so constants come from `vk.lib` (the cdef, which
is right); out-structs must be allocated by us with the right sType; extension functions come from
vkGetDeviceProcAddr; vkGetBufferDeviceAddress must be called through the raw cffi function.
"""
from __future__ import annotations

import os
import weakref
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import vulkan as vk

from .errors import GpuError, UnsupportedError, ValidationError, remedy

lib, ffi = vk.lib, vk.ffi

# Constants the package lacks or has as None (defined by value, from the spec).
BUFFER_USAGE_SHADER_DEVICE_ADDRESS = 0x20000
BUFFER_USAGE_AS_BUILD_INPUT = 0x80000
BUFFER_USAGE_AS_STORAGE = 0x100000
BUFFER_USAGE_SBT = 0x400
MEMORY_ALLOCATE_DEVICE_ADDRESS = 0x2
WHOLE_SIZE = 0xFFFFFFFFFFFFFFFF

_VK_ERRORS = {getattr(lib, n): n for n in dir(lib) if n.startswith("VK_ERROR_") and isinstance(getattr(lib, n), int)}


def _error_name(exc: Exception) -> str:
    """Map an exception of the `vulkan` wrapper to the VkResult name it stands for."""
    if isinstance(exc, KeyError) and exc.args and isinstance(exc.args[0], int):
        # The package's exception table is keyed by wrong values for a few codes (vulkan-stack.md).
        return _VK_ERRORS.get(exc.args[0], f"VkResult {exc.args[0]}")
    name = type(exc).__name__  # e.g. VkErrorOutOfDeviceMemory
    out = "VK"
    for ch in name[2:]:
        out += ("_" + ch) if ch.isupper() else ch.upper()
    return out.replace("_KHR", "_KHR").replace("_EXT", "_EXT")


def call(what: str, fn, *args, **kwargs):
    """Call a Vulkan wrapper; turn its failures into a GpuError that names the call and a remedy."""
    try:
        return fn(*args, **kwargs)
    except (vk.VkError, KeyError) as exc:
        code = _error_name(exc)
        raise GpuError(f"{what} failed with {code}: {remedy(code)}") from None


# ----------------------------------------------------------------------------------------------
# Validation messages: the package stores one debug callback per process; each messenger passes
# its context's key as pUserData, so a message lands only in the context that caused it.
_live_contexts: "weakref.WeakSet[Context]" = weakref.WeakSet()
_contexts_by_key: "weakref.WeakValueDictionary[int, Context]" = weakref.WeakValueDictionary()
_next_key = [1]

# Known, harmless messages of the validation layers shipped with Debian 12 (1.3.239) when they
# meet a 1.4 driver; matched by message-id name.
_IGNORED_MESSAGE_IDS = ("Loader Message", "UNASSIGNED-BestPractices", "VUID-VkDeviceCreateInfo-pNext-pNext")


def _debug_callback(severity, types, data, user_data):
    msg = ffi.string(data.pMessage).decode(errors="replace")
    msg_id = ffi.string(data.pMessageIdName).decode(errors="replace") if data.pMessageIdName else ""
    if any(msg_id.startswith(i) for i in _IGNORED_MESSAGE_IDS):
        return 0
    key = int(ffi.cast("uintptr_t", user_data)) if user_data else 0
    owner = _contexts_by_key.get(key)
    targets = [owner] if owner is not None else list(_live_contexts)
    if severity & lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT:
        for ctx in targets:
            ctx.validation_errors.append(f"{msg_id}: {msg}")
    elif severity & lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT:
        for ctx in targets:
            ctx.validation_warnings.append(f"{msg_id}: {msg}")
    return 0


def _version(v: int) -> str:
    return f"{v >> 22}.{(v >> 12) & 0x3FF}.{v & 0xFFF}"


# ----------------------------------------------------------------------------------------------
@dataclass
class DeviceInfo:
    """What a physical device is and what it can do, as plain Python data."""
    name: str
    driver_name: str
    driver_info: str
    api_version: str
    device_type: str
    extensions: set[str]
    features: dict[str, bool]
    limits: dict[str, float]
    timestamp_period_ns: float
    timestamp_valid_bits: int
    rt_properties: dict[str, int] = field(default_factory=dict)

    def has(self, feature: str) -> bool:
        return self.features.get(feature, False)

    def why_not(self, feature: str) -> str | None:
        """None when the feature is available, else a readable reason."""
        if self.has(feature):
            return None
        ext = FEATURE_EXTENSIONS.get(feature)
        if ext and ext not in self.extensions:
            return f"{self.name} ({self.driver_info}) does not expose {ext}"
        return f"{self.name} ({self.driver_info}) does not support {feature}"


# feature name -> the extension that provides it
FEATURE_EXTENSIONS = {
    "acceleration_structure": "VK_KHR_acceleration_structure",
    "ray_query": "VK_KHR_ray_query",
    "ray_tracing_pipeline": "VK_KHR_ray_tracing_pipeline",
}
_DEVICE_TYPES = {0: "other", 1: "integrated-gpu", 2: "discrete-gpu", 3: "virtual-gpu", 4: "cpu"}
_TYPE_PREFERENCE = {"discrete-gpu": 0, "integrated-gpu": 1, "virtual-gpu": 2, "other": 3, "cpu": 4}


def _feature_chain():
    """Properly typed feature structs, chained. Returns (features2, parts) with parts kept alive."""
    f12 = vk.VkPhysicalDeviceVulkan12Features(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES)
    f13 = vk.VkPhysicalDeviceVulkan13Features(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES)
    fas = vk.VkPhysicalDeviceAccelerationStructureFeaturesKHR(
        sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR)
    frq = vk.VkPhysicalDeviceRayQueryFeaturesKHR(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_QUERY_FEATURES_KHR)
    frt = vk.VkPhysicalDeviceRayTracingPipelineFeaturesKHR(
        sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_FEATURES_KHR)
    return f12, f13, fas, frq, frt


def _link(structs):
    """Chain structs through pNext in order; returns the first."""
    for a, b in zip(structs, structs[1:]):
        a.pNext = ffi.addressof(b)
    structs[-1].pNext = ffi.NULL
    return structs[0]


def _probe(phys) -> DeviceInfo:
    props = vk.vkGetPhysicalDeviceProperties(phys)
    exts = {e.extensionName for e in vk.vkEnumerateDeviceExtensionProperties(phys, None)}
    drv = vk.VkPhysicalDeviceDriverProperties(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES)
    rtp = vk.VkPhysicalDeviceRayTracingPipelinePropertiesKHR(
        sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_PROPERTIES_KHR)
    chain = [drv] + ([rtp] if "VK_KHR_ray_tracing_pipeline" in exts else [])
    p2 = vk.VkPhysicalDeviceProperties2(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2,
                                        pNext=ffi.addressof(_link(chain)))
    vk.vkGetPhysicalDeviceProperties2(phys, p2)

    f12, f13, fas, frq, frt = _feature_chain()
    parts = [f12, f13]
    if "VK_KHR_acceleration_structure" in exts:
        parts.append(fas)
    if "VK_KHR_ray_query" in exts:
        parts.append(frq)
    if "VK_KHR_ray_tracing_pipeline" in exts:
        parts.append(frt)
    f2 = vk.VkPhysicalDeviceFeatures2(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2,
                                      pNext=ffi.addressof(_link(parts)))
    vk.vkGetPhysicalDeviceFeatures2(phys, f2)
    core = f2.features
    has_as = "VK_KHR_acceleration_structure" in exts and bool(fas.accelerationStructure) \
        and "VK_KHR_deferred_host_operations" in exts
    features = {
        "buffer_device_address": bool(f12.bufferDeviceAddress),
        "dynamic_rendering": bool(f13.dynamicRendering),
        "acceleration_structure": has_as,
        "ray_query": has_as and "VK_KHR_ray_query" in exts and bool(frq.rayQuery),
        "ray_tracing_pipeline": has_as and "VK_KHR_ray_tracing_pipeline" in exts and bool(frt.rayTracingPipeline),
        "pipeline_statistics": bool(core.pipelineStatisticsQuery),
        "fragment_stores_and_atomics": bool(core.fragmentStoresAndAtomics),
        "independent_blend": bool(core.independentBlend),
        "shader_int64": bool(core.shaderInt64),
        "depth_clamp": bool(core.depthClamp),
    }
    lim = props.limits
    limits = {
        "max_storage_buffer_range": lim.maxStorageBufferRange,
        "max_compute_work_group_count_x": lim.maxComputeWorkGroupCount[0],
        "max_image_dimension_2d": lim.maxImageDimension2D,
        "max_image_array_layers": lim.maxImageArrayLayers,
        "max_push_constants_size": lim.maxPushConstantsSize,
        "max_draw_indirect_count": lim.maxDrawIndirectCount,
    }
    if has_as:
        asp = vk.VkPhysicalDeviceAccelerationStructurePropertiesKHR(
            sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_PROPERTIES_KHR)
        p2b = vk.VkPhysicalDeviceProperties2(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2,
                                             pNext=ffi.addressof(asp))
        vk.vkGetPhysicalDeviceProperties2(phys, p2b)
        limits["max_primitive_count"] = asp.maxPrimitiveCount
        limits["max_instance_count"] = asp.maxInstanceCount
        limits["min_scratch_offset_alignment"] = asp.minAccelerationStructureScratchOffsetAlignment
    rt = {}
    if "VK_KHR_ray_tracing_pipeline" in exts:
        rt = {"handle_size": rtp.shaderGroupHandleSize, "handle_alignment": rtp.shaderGroupHandleAlignment,
              "base_alignment": rtp.shaderGroupBaseAlignment, "max_recursion": rtp.maxRayRecursionDepth}
    qf = vk.vkGetPhysicalDeviceQueueFamilyProperties(phys)
    valid_bits = max((q.timestampValidBits for q in qf if q.queueFlags & lib.VK_QUEUE_COMPUTE_BIT), default=0)
    return DeviceInfo(
        name=props.deviceName, driver_name=ffi.string(drv.driverName).decode(),
        driver_info=ffi.string(drv.driverInfo).decode(), api_version=_version(props.apiVersion),
        device_type=_DEVICE_TYPES.get(props.deviceType, "other"), extensions=exts, features=features,
        limits=limits, timestamp_period_ns=float(lim.timestampPeriod), timestamp_valid_bits=valid_bits,
        rt_properties=rt)


# ----------------------------------------------------------------------------------------------
class Resource:
    """Base of everything the context creates: released once, deterministically."""
    _released = False

    def release(self):
        if not self._released:
            self._released = True
            self._destroy()
            owner = getattr(self, "ctx", None)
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

    def __init__(self, ctx: "Context", size: int, usage: int, host_visible: bool):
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
        self.memory = ctx._allocate(req, want, prefer=lib.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT,
                                    device_address=bool(usage & BUFFER_USAGE_SHADER_DEVICE_ADDRESS),
                                    what=f"a {self.size}-byte buffer")
        vk.vkBindBufferMemory(dev, self.handle, self.memory, 0)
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
_NUMPY_OF = {"rgba8": np.uint8, "rgba16f": np.float16, "rgba32f": np.float32, "r32ui": np.uint32,
             "rg32ui": np.uint32, "d32": np.float32, "d24s8": np.uint32, "d16": np.uint16}
# d24s8 reads back its depth aspect as one uint32 a texel (24-bit depth in the low bits).
_CHANNELS = {"rgba8": 4, "rgba16f": 4, "rgba32f": 4, "r32ui": 1, "rg32ui": 2, "d32": 1, "d24s8": 1, "d16": 1}


class Image(Resource):
    """A 2D (array) image in device memory, kept in VK_IMAGE_LAYOUT_GENERAL for its whole life so
    that passes can use it as attachment, storage and sampled image without layout bookkeeping."""

    def __init__(self, ctx: "Context", width: int, height: int, fmt: str, usage: int, layers: int = 1,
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
        self.memory = ctx._allocate(req, lib.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT,
                                    what=f"a {width}x{height} {fmt} image")
        vk.vkBindImageMemory(dev, self.handle, self.memory, 0)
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
            arr = staging.read(_NUMPY_OF[self.fmt]).reshape(self.layers, self.height, self.width,
                                                            _CHANNELS[self.fmt])
        finally:
            staging.release()
        return arr if self.layers > 1 else arr[0]

    def write(self, data: np.ndarray):
        arr = np.ascontiguousarray(data, dtype=_NUMPY_OF[self.fmt])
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
    def __init__(self, ctx: "Context", linear: bool = True):
        self.ctx = ctx
        filt = lib.VK_FILTER_LINEAR if linear else lib.VK_FILTER_NEAREST
        clamp = lib.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE
        self.handle = call("vkCreateSampler", vk.vkCreateSampler, ctx.device, vk.VkSamplerCreateInfo(
            magFilter=filt, minFilter=filt, mipmapMode=lib.VK_SAMPLER_MIPMAP_MODE_NEAREST,
            addressModeU=clamp, addressModeV=clamp, addressModeW=clamp, maxLod=0.0), None)

    def _destroy(self):
        vk.vkDestroySampler(self.ctx.device, self.handle, None)


# ----------------------------------------------------------------------------------------------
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
        self._create_instance()
        try:
            self._select_device(device)
            self._create_device()
        except Exception:
            self._destroy_instance()
            raise
        _live_contexts.add(self)

    # -- set-up --------------------------------------------------------------------------------
    def _create_instance(self):
        layers, exts = [], []
        if self.validation:
            have = {lp.layerName for lp in vk.vkEnumerateInstanceLayerProperties()}
            if "VK_LAYER_KHRONOS_validation" not in have:
                raise GpuError("validation requested but VK_LAYER_KHRONOS_validation is not installed: "
                               "run `make test` (installs vulkan-validationlayers) or unset DECALBENCH_VALIDATION")
            layers.append("VK_LAYER_KHRONOS_validation")
            exts.append("VK_EXT_debug_utils")
        app = vk.VkApplicationInfo(pApplicationName="decalbench", applicationVersion=1, pEngineName="decalbench",
                                   engineVersion=1, apiVersion=vk.VK_MAKE_VERSION(1, 3, 0))
        self.instance = call("vkCreateInstance", vk.vkCreateInstance, vk.VkInstanceCreateInfo(
            pApplicationInfo=app, enabledLayerCount=len(layers), ppEnabledLayerNames=layers,
            enabledExtensionCount=len(exts), ppEnabledExtensionNames=exts), None)
        if self.validation:
            create = vk.vkGetInstanceProcAddr(self.instance, "vkCreateDebugUtilsMessengerEXT")
            sev = (lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT | lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT)
            typ = (lib.VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | lib.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT)
            self._key = _next_key[0]
            _next_key[0] += 1
            _contexts_by_key[self._key] = self
            self._messenger = create(self.instance, vk.VkDebugUtilsMessengerCreateInfoEXT(
                messageSeverity=sev, messageType=typ, pfnUserCallback=_debug_callback,
                pUserData=ffi.cast("void *", self._key)), None)

    def _select_device(self, wanted: str | None):
        phys = call("vkEnumeratePhysicalDevices", vk.vkEnumeratePhysicalDevices, self.instance)
        if not phys:
            raise GpuError("no Vulkan device found: run `make test` (installs Mesa's lavapipe) or install a GPU driver")
        infos = [(p, _probe(p)) for p in phys]
        if wanted:
            match = [(p, i) for p, i in infos if wanted.lower() in i.name.lower()]
            if not match:
                names = ", ".join(repr(i.name) for _, i in infos)
                raise GpuError(f"--device {wanted!r} matches no Vulkan device; available: {names}")
            infos = match
        infos.sort(key=lambda pi: _TYPE_PREFERENCE[pi[1].device_type])
        self.physical, self.info = infos[0]
        if not self.info.has("dynamic_rendering"):
            raise UnsupportedError(f"{self.info.name} lacks Vulkan 1.3 dynamic rendering: decalbench needs "
                                   "Vulkan 1.3 (Mesa >= 25 for lavapipe)")
        self.memory_properties = vk.vkGetPhysicalDeviceMemoryProperties(self.physical)

    def _create_device(self):
        info = self.info
        families = vk.vkGetPhysicalDeviceQueueFamilyProperties(self.physical)
        want = lib.VK_QUEUE_GRAPHICS_BIT | lib.VK_QUEUE_COMPUTE_BIT
        self.queue_family = next((i for i, q in enumerate(families) if q.queueFlags & want == want), None)
        if self.queue_family is None:
            raise UnsupportedError(f"{info.name} has no queue with graphics and compute")
        exts = []
        f12, f13, fas, frq, frt = _feature_chain()
        f12.bufferDeviceAddress = info.has("buffer_device_address")
        f13.dynamicRendering = 1
        chain = [f12, f13]
        if info.has("acceleration_structure"):
            exts += ["VK_KHR_acceleration_structure", "VK_KHR_deferred_host_operations"]
            fas.accelerationStructure = 1
            chain.append(fas)
        if info.has("ray_query"):
            exts.append("VK_KHR_ray_query")
            frq.rayQuery = 1
            chain.append(frq)
        if info.has("ray_tracing_pipeline"):
            exts.append("VK_KHR_ray_tracing_pipeline")
            frt.rayTracingPipeline = 1
            chain.append(frt)
        core = vk.VkPhysicalDeviceFeatures(
            pipelineStatisticsQuery=info.has("pipeline_statistics"),
            fragmentStoresAndAtomics=info.has("fragment_stores_and_atomics"),
            independentBlend=info.has("independent_blend"), shaderInt64=info.has("shader_int64"),
            depthClamp=info.has("depth_clamp"))
        f2 = vk.VkPhysicalDeviceFeatures2(sType=lib.VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2,
                                          features=core, pNext=ffi.addressof(_link(chain)))
        queue_info = vk.VkDeviceQueueCreateInfo(queueFamilyIndex=self.queue_family, queueCount=1,
                                                pQueuePriorities=[1.0])
        self.device = call("vkCreateDevice", vk.vkCreateDevice, self.physical, vk.VkDeviceCreateInfo(
            pNext=ffi.addressof(f2), queueCreateInfoCount=1, pQueueCreateInfos=[queue_info],
            enabledExtensionCount=len(exts), ppEnabledExtensionNames=exts or None), None)
        self.enabled_extensions = exts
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

    # -- memory --------------------------------------------------------------------------------
    def _allocate(self, req, want: int, prefer: int = 0, device_address: bool = False, what: str = "memory"):
        mp = self.memory_properties
        candidates = [i for i in range(mp.memoryTypeCount)
                      if req.memoryTypeBits & (1 << i) and mp.memoryTypes[i].propertyFlags & want == want]
        if not candidates:
            raise GpuError(f"no memory type for {what} (flags {want:#x})")
        candidates.sort(key=lambda i: 0 if mp.memoryTypes[i].propertyFlags & prefer == prefer else 1)
        flags = vk.VkMemoryAllocateFlagsInfo(flags=MEMORY_ALLOCATE_DEVICE_ADDRESS) if device_address else None
        last = None
        for t in candidates:  # fall back to the next type when a heap is full (e.g. a small BAR heap)
            try:
                return vk.vkAllocateMemory(self.device, vk.VkMemoryAllocateInfo(
                    pNext=ffi.addressof(flags) if flags is not None else None,
                    allocationSize=req.size, memoryTypeIndex=t), None)
            except (vk.VkErrorOutOfDeviceMemory, vk.VkErrorOutOfHostMemory) as exc:
                last = exc
        code = _error_name(last)
        raise GpuError(f"allocating {req.size / 2**20:.1f} MiB for {what} failed with {code}: {remedy(code)}")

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
            img.write(data.astype(_NUMPY_OF[fmt]))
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
    def commands(self) -> "Commands":
        from .commands import Commands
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

    def submit(self, cmd: "Commands", wait: bool = True):
        call("vkQueueSubmit", vk.vkQueueSubmit, self.queue, 1,
             [vk.VkSubmitInfo(commandBufferCount=1, pCommandBuffers=[cmd.handle])], self.fence)
        if wait:
            self.wait()

    def wait(self):
        call("vkWaitForFences", vk.vkWaitForFences, self.device, 1, [self.fence], vk.VK_TRUE, 2**63 - 1)
        vk.vkResetFences(self.device, 1, [self.fence])
        self.check_validation()

    def check_validation(self):
        """Raise ValidationError when the validation layer has reported errors (tests run with it on)."""
        if self.validation_errors:
            errors, self.validation_errors = self.validation_errors, []
            raise ValidationError(f"{len(errors)} validation error(s):\n" + "\n".join(errors[:5]))

    # -- tear-down -----------------------------------------------------------------------------
    def _destroy(self):
        vk.vkDeviceWaitIdle(self.device)
        for res in reversed(list(self._children.values())):
            res.release()
        self._children.clear()
        vk.vkDestroyFence(self.device, self.fence, None)
        vk.vkDestroyPipelineCache(self.device, self.pipeline_cache, None)
        vk.vkDestroyCommandPool(self.device, self.command_pool, None)
        vk.vkDestroyDevice(self.device, None)
        self._destroy_instance()
        _live_contexts.discard(self)

    def _destroy_instance(self):
        if self._messenger is not None:
            destroy = vk.vkGetInstanceProcAddr(self.instance, "vkDestroyDebugUtilsMessengerEXT")
            destroy(self.instance, self._messenger, None)
            self._messenger = None
        vk.vkDestroyInstance(self.instance, None)


def list_devices() -> list[DeviceInfo]:
    """Every Vulkan device on this machine, probed (for `decalbench doctor`)."""
    inst = call("vkCreateInstance", vk.vkCreateInstance, vk.VkInstanceCreateInfo(
        pApplicationInfo=vk.VkApplicationInfo(apiVersion=vk.VK_MAKE_VERSION(1, 3, 0))), None)
    try:
        return [_probe(p) for p in vk.vkEnumeratePhysicalDevices(inst)]
    finally:
        vk.vkDestroyInstance(inst, None)
