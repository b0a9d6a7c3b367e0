"""The `vulkan` package as this layer uses it: its cffi handles (`lib`, `ffi`), the constants it
lacks, and `call`, which turns a failing wrapper call into a GpuError that names the call, the
VkResult and a remedy.

Facts this module relies on (see shared/design/vulkan-stack.md): the package's own VK_* constants
are wrong for some extension values, so constants come from `vk.lib` (the cdef, which is right);
several promoted-to-core bits are missing or None, so they are defined here by value; its
exception table is keyed by wrong values for a few error codes.
"""
from __future__ import annotations

import vulkan as vk

from .errors import GpuError, remedy

lib, ffi = vk.lib, vk.ffi

# Constants the package lacks or has as None (defined by value, from the spec).
BUFFER_USAGE_SHADER_DEVICE_ADDRESS = 0x20000
BUFFER_USAGE_AS_BUILD_INPUT = 0x80000
BUFFER_USAGE_AS_STORAGE = 0x100000
BUFFER_USAGE_SBT = 0x400
MEMORY_ALLOCATE_DEVICE_ADDRESS = 0x2

_VK_ERRORS = {getattr(lib, n): n for n in dir(lib) if n.startswith("VK_ERROR_") and isinstance(getattr(lib, n), int)}


def error_name(exc: Exception) -> str:
    """Map an exception of the `vulkan` wrapper to the VkResult name it stands for."""
    if isinstance(exc, KeyError) and exc.args and isinstance(exc.args[0], int):
        # The package's exception table is keyed by wrong values for a few codes (vulkan-stack.md).
        return _VK_ERRORS.get(exc.args[0], f"VkResult {exc.args[0]}")
    name = type(exc).__name__  # e.g. VkErrorOutOfDeviceMemory
    out = "VK"
    for ch in name[2:]:
        out += ("_" + ch) if ch.isupper() else ch.upper()
    return out


def call(what: str, fn, *args, **kwargs):
    """Call a Vulkan wrapper; turn its failures into a GpuError that names the call and a remedy."""
    try:
        return fn(*args, **kwargs)
    except (vk.VkError, KeyError) as exc:
        code = error_name(exc)
        raise GpuError(f"{what} failed with {code}: {remedy(code)}") from None
