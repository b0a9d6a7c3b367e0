"""Instance and device: what a physical device is and can do (DeviceInfo, probed through
properly typed Features2 / Properties2 chains), which one a context picks, and the logical
device created with exactly the features and extensions the probe found.

Facts this module relies on (see shared/design/vulkan-stack.md): out-structs must be ours, with
the right sType, so the driver fills the pNext chain in place; features are enabled through a
VkPhysicalDeviceFeatures2 chain on VkDeviceCreateInfo.pNext (pEnabledFeatures stays unset); every
struct of a chain must stay referenced until the call returns.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import vulkan as vk

from .binding import call, ffi, lib
from .errors import GpuError, UnsupportedError

API_VERSION = vk.VK_MAKE_VERSION(1, 3, 0)
VALIDATION_LAYER = "VK_LAYER_KHRONOS_validation"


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


def _version(v: int) -> str:
    return f"{v >> 22}.{(v >> 12) & 0x3FF}.{v & 0xFFF}"


def _feature_chain():
    """Properly typed feature structs (not chained yet): Vulkan 1.2, 1.3, acceleration structure,
    ray query, ray-tracing pipeline."""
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


def probe(phys) -> DeviceInfo:
    """Everything the suite needs to know about one physical device."""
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


def stack_versions() -> dict:
    """The Vulkan loader's instance version and the installed layers (name: spec version /
    implementation version): what ran between the suite and the driver."""
    out = {"loader": "unknown", "layers": {}}
    try:
        out["loader"] = _version(vk.vkEnumerateInstanceVersion())
        out["layers"] = {lp.layerName: f"{_version(lp.specVersion)} / {lp.implementationVersion}"
                         for lp in vk.vkEnumerateInstanceLayerProperties()}
    except Exception as exc:  # a missing loader is reported by the Context; this only describes
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out


def create_instance(validation: bool):
    """A Vulkan 1.3 instance; with `validation`, with the Khronos layer and debug utils enabled."""
    layers, exts = [], []
    if validation:
        have = {lp.layerName for lp in vk.vkEnumerateInstanceLayerProperties()}
        if VALIDATION_LAYER not in have:
            raise GpuError(f"validation requested but {VALIDATION_LAYER} is not installed: "
                           "run `make test` (installs vulkan-validationlayers) or unset DECALBENCH_VALIDATION")
        layers.append(VALIDATION_LAYER)
        exts.append("VK_EXT_debug_utils")
    app = vk.VkApplicationInfo(pApplicationName="decalbench", applicationVersion=1, pEngineName="decalbench",
                               engineVersion=1, apiVersion=API_VERSION)
    return call("vkCreateInstance", vk.vkCreateInstance, vk.VkInstanceCreateInfo(
        pApplicationInfo=app, enabledLayerCount=len(layers), ppEnabledLayerNames=layers,
        enabledExtensionCount=len(exts), ppEnabledExtensionNames=exts), None)


def select_device(instance, wanted: str | None):
    """(physical device, DeviceInfo) of the device whose name contains `wanted` (or `@N`: the Nth
    in enumeration order, as list_devices() lists them), or of the most GPU-like one (discrete
    before integrated before virtual before CPU)."""
    phys = call("vkEnumeratePhysicalDevices", vk.vkEnumeratePhysicalDevices, instance)
    if not phys:
        raise GpuError("no Vulkan device found: run `make test` (installs Mesa's lavapipe) or install a GPU driver")
    infos = [(p, probe(p)) for p in phys]
    if wanted and wanted.startswith("@") and wanted[1:].isdigit():  # by index: identical GPUs share a name
        i = int(wanted[1:])
        if i >= len(infos):
            names = ", ".join(f"@{j} {inf.name!r}" for j, (_, inf) in enumerate(infos))
            raise GpuError(f"--device {wanted}: no device {i}; available: {names}")
        infos = [infos[i]]
    elif wanted:
        match = [(p, i) for p, i in infos if wanted.lower() in i.name.lower()]
        if not match:
            names = ", ".join(repr(i.name) for _, i in infos)
            raise GpuError(f"--device {wanted!r} matches no Vulkan device; available: {names}")
        infos = match
    infos.sort(key=lambda pi: _TYPE_PREFERENCE[pi[1].device_type])
    physical, info = infos[0]
    if not info.has("dynamic_rendering"):
        raise UnsupportedError(f"{info.name} lacks Vulkan 1.3 dynamic rendering: decalbench needs "
                               "Vulkan 1.3 (Mesa >= 25 for lavapipe)")
    return physical, info


def create_device(physical, info: DeviceInfo):
    """The logical device with every feature `info` reports enabled, and one queue of a family
    with graphics and compute. Returns (device, queue family index, enabled extensions)."""
    families = vk.vkGetPhysicalDeviceQueueFamilyProperties(physical)
    want = lib.VK_QUEUE_GRAPHICS_BIT | lib.VK_QUEUE_COMPUTE_BIT
    queue_family = next((i for i, q in enumerate(families) if q.queueFlags & want == want), None)
    if queue_family is None:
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
    queue_info = vk.VkDeviceQueueCreateInfo(queueFamilyIndex=queue_family, queueCount=1, pQueuePriorities=[1.0])
    device = call("vkCreateDevice", vk.vkCreateDevice, physical, vk.VkDeviceCreateInfo(
        pNext=ffi.addressof(f2), queueCreateInfoCount=1, pQueueCreateInfos=[queue_info],
        enabledExtensionCount=len(exts), ppEnabledExtensionNames=exts or None), None)
    return device, queue_family, exts


def list_devices() -> list[DeviceInfo]:
    """Every Vulkan device on this machine, probed (for `decalbench doctor`)."""
    inst = call("vkCreateInstance", vk.vkCreateInstance, vk.VkInstanceCreateInfo(
        pApplicationInfo=vk.VkApplicationInfo(apiVersion=API_VERSION)), None)
    try:
        return [probe(p) for p in vk.vkEnumeratePhysicalDevices(inst)]
    finally:
        vk.vkDestroyInstance(inst, None)
