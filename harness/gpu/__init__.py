"""The one door to Vulkan. Nothing outside this package imports `vulkan`."""
from .context import Buffer, Context, DeviceInfo, Image, Sampler, list_devices, lib as _lib
from .commands import Commands
from .errors import GpuError, UnsupportedError, ValidationError
from .pipelines import BindGroup, ComputePipeline, GraphicsPipeline, SetLayout
from .queries import StatisticsPool, TimestampPool
from .shaders import compile_file, compile_source

# Buffer usage bits a technique may ask for, by name (so techniques never see Vulkan enums).
USAGE = {
    "uniform": _lib.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT,
    "indirect": _lib.VK_BUFFER_USAGE_INDIRECT_BUFFER_BIT,
    "as_input": 0x80000,
    "as_storage": 0x100000,
    "sbt": 0x400,
}
