"""Watching what the code asks of Vulkan and of the SPIR-V loader, for tests that hold a stretch of
code to doing none of it (a refused point allocates nothing; a timed frame creates, allocates,
updates, records and compiles nothing).

Every call goes through the `vulkan` package's module attributes (harness.gpu calls `vk.vkX`),
except the extension functions, which come from vkGetDeviceProcAddr: Context.proc and the raw
cffi pointers of harness.gpu.accel._raw_proc, wrapped here too, so a creation through either is
seen as well.
"""
import sys

import vulkan

# Object creation and memory allocation (vkCreate*, vkAllocate*: memory, command buffers, sets).
CREATES = ("vkCreate", "vkAllocate")
# ... and everything else a frame's set-up does once: binding memory, mapping it, writing
# descriptor sets, recording command buffers (vkCmd* outside a recording does not exist).
SETUP = CREATES + ("vkBind", "vkMapMemory", "vkUpdateDescriptorSet", "vkBeginCommandBuffer",
                   "vkEndCommandBuffer", "vkResetCommandBuffer", "vkCmd")


def _wrap(name, fn, seen):
    def wrapper(*a, **kw):
        seen(name)
        return fn(*a, **kw)
    return wrapper


def watch_vulkan(monkeypatch, seen, prefixes=CREATES):
    """Call seen(name) before every Vulkan call whose name starts with one of `prefixes`."""
    for name in dir(vulkan):
        if name.startswith(prefixes) and callable(getattr(vulkan, name)):
            monkeypatch.setattr(vulkan, name, _wrap(name, getattr(vulkan, name), seen))
    from harness.gpu import accel, context, rt_pipeline
    proc, raw = context.Context.proc, accel._raw_proc

    def watched_proc(self, name):
        fn = proc(self, name)
        return _wrap(name, fn, seen) if name.startswith(prefixes) else fn

    def watched_raw(ctx, name, pfn):
        fn = raw(ctx, name, pfn)
        return _wrap(name, fn, seen) if name.startswith(prefixes) else fn

    monkeypatch.setattr(context.Context, "proc", watched_proc)
    for mod in (accel, rt_pipeline):
        monkeypatch.setattr(mod, "_raw_proc", watched_raw)


def watch_shaders(monkeypatch, loaded, compiled):
    """loaded(name): a shader's SPIR-V was asked for (compiled or read from a cache);
    compiled(name): glslang ran for it (a cache miss)."""
    from harness.gpu import shaders
    load, run = shaders.compile_source, shaders.subprocess.run

    def watched_load(source, stage, name="shader"):
        loaded(name)
        _compiling.append(name)
        try:
            return load(source, stage, name)
        finally:
            _compiling.pop()

    def watched_run(args, *a, **kw):
        if _compiling and "-o" in list(args):  # glslang compiling, not asked for its version
            compiled(_compiling[-1])
        return run(args, *a, **kw)

    # every module that holds its own reference to compile_source (harness.gpu re-exports it)
    for mod in list(sys.modules.values()):
        if getattr(mod, "compile_source", None) is load:
            monkeypatch.setattr(mod, "compile_source", watched_load)
    monkeypatch.setattr(shaders.subprocess, "run", watched_run)


_compiling: list[str] = []  # the shaders being loaded now (innermost last)
