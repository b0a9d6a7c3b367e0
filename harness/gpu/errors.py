"""Errors raised by the Vulkan layer. Each one says what went wrong and what to do about it;
no cffi or Vulkan traceback reaches user code."""


class GpuError(RuntimeError):
    """A Vulkan call failed. The message names the call, the result code and a remedy."""


class UnsupportedError(GpuError):
    """The device lacks a feature or extension a technique needs."""


class ValidationError(GpuError):
    """The Khronos validation layer reported an error (raised in tests)."""


_REMEDIES = {
    "VK_ERROR_OUT_OF_DEVICE_MEMORY": "the scene does not fit in GPU memory: render fewer decals/lights or a smaller resolution",
    "VK_ERROR_OUT_OF_HOST_MEMORY": "the host ran out of memory: render fewer decals/lights or a smaller resolution",
    "VK_ERROR_INITIALIZATION_FAILED": "no usable Vulkan driver: run `make test` (installs Mesa's lavapipe) or check your GPU driver",
    "VK_ERROR_INCOMPATIBLE_DRIVER": "no usable Vulkan 1.3 driver was found: check that an ICD json is found (VK_DRIVER_FILES) and its library loads (the NVIDIA ICD needs libglvnd: libGLX.so.0); lavapipe needs Mesa >= 25",
    "VK_ERROR_EXTENSION_NOT_PRESENT": "the driver lacks an extension: run `decalbench doctor` to see which techniques can run",
    "VK_ERROR_FEATURE_NOT_PRESENT": "the driver lacks a feature: run `decalbench doctor` to see which techniques can run",
    "VK_ERROR_LAYER_NOT_PRESENT": "the Khronos validation layer is missing: install vulkan-validationlayers or unset DECALBENCH_VALIDATION",
    "VK_ERROR_DEVICE_LOST": "the GPU reset (a shader ran too long or crashed): try fewer decals/lights or a smaller resolution",
    "VK_ERROR_OUT_OF_POOL_MEMORY": "a descriptor pool is exhausted (a decalbench bug: please report it)",
}


def remedy(code_name: str) -> str:
    return _REMEDIES.get(code_name, "see `decalbench doctor` for what this device supports")
