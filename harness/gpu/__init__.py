"""The one door to Vulkan. Nothing outside this package imports `vulkan`.

Modules, bottom up: errors (GpuError and its kinds), binding (the `vulkan` package's handles,
missing constants, `call`), device (DeviceInfo, probing, instance and device creation),
validation (validation-layer messages routed to their context), resources (buffers, images,
samplers), commands (command buffers), context (Context: owns the device and everything it
creates), pipelines, queries, shaders (GLSL -> SPIR-V, `preamble`), and, imported by name,
accel, accel_triangles and rt_pipeline (ray tracing).
"""
from .commands import Commands
from .context import Context
from .device import DeviceInfo, list_devices, stack_versions
from .errors import GpuError, UnsupportedError, ValidationError
from .pipelines import BindGroup, ComputePipeline, GraphicsPipeline, SetLayout, declared_group
from .reflect import BindingError
from .queries import StatisticsPool, TimestampPool
from .resources import Buffer, Image, Sampler
from .shaders import compile_file, compile_source, preamble
