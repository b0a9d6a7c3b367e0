"""The Vulkan layer: buffers, errors, the SPIR-V cache, validation plumbing, leaks."""
import gc
import resource
import shutil

import numpy as np
import pytest

from harness import gpu
from harness.gpu import shaders


def test_zero_sized_buffer_never_reaches_vulkan(ctx):
    buf = ctx.array_buffer(np.zeros(0, np.float32))
    assert buf.size == 0 and buf.alloc_size == 16
    assert buf.read(np.float32).size == 0
    buf.release()


def test_buffer_roundtrip_and_device_address(ctx):
    data = np.arange(1000, dtype=np.uint32)
    buf = ctx.array_buffer(data)
    assert np.array_equal(buf.read(np.uint32), data)
    assert buf.address != 0
    with pytest.raises(gpu.GpuError, match="overflows"):
        buf.write(np.zeros(2000, np.uint32))
    buf.release()


def test_out_of_memory_is_a_clear_error(ctx):
    with pytest.raises(gpu.GpuError, match=r"(fewer decals|memory|MiB)"):
        ctx.buffer(1 << 46, host_visible=False)
    ctx.validation_errors.clear()  # the layer may also flag the absurd size; that is the point


def test_unknown_device_lists_the_available_ones(ctx):
    with pytest.raises(gpu.GpuError, match="available: ") as err:
        gpu.Context(device="no-such-gpu", validation=False)
    assert repr(ctx.info.name) in str(err.value), "the device this suite runs on is listed"


def test_validation_errors_are_raised():
    with gpu.Context(validation=True) as c:
        # Recording a dispatch with no pipeline bound is invalid (never submitted).
        cmd = c.commands()
        cmd.begin()
        cmd.dispatch(1)
        cmd.end()
        cmd.release()
        assert c.validation_errors, "the validation layer reported nothing"
        with pytest.raises(gpu.ValidationError):
            c.check_validation()


def _shader_tree(tmp_path):
    root = tmp_path / "shaders"
    (root / "include").mkdir(parents=True)
    (root / "include" / "value.glsl").write_text("const float VALUE = 1.0;\n")
    (root / "fill.comp").write_text(
        '#version 460\n#include "value.glsl"\nlayout(local_size_x = 1) in;\n'
        "layout(std430, binding = 0) buffer B { float x[]; };\nvoid main() { x[0] = VALUE; }\n")
    return root


def test_spirv_cache_rebuilds_when_an_include_changes(tmp_path, monkeypatch):
    root = _shader_tree(tmp_path)
    monkeypatch.setattr(shaders, "SHADER_DIR", root)
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "cache"))
    a = shaders.compile_file("fill.comp")
    assert len(list((tmp_path / "cache").iterdir())) == 1
    assert shaders.compile_file("fill.comp") == a  # cache hit
    assert len(list((tmp_path / "cache").iterdir())) == 1
    (root / "include" / "value.glsl").write_text("const float VALUE = 2.0;\n")
    b = shaders.compile_file("fill.comp")
    assert b != a, "an edited include must not give a stale module"
    assert len(list((tmp_path / "cache").iterdir())) == 2


def test_shader_compile_error_names_the_file(tmp_path, monkeypatch):
    root = _shader_tree(tmp_path)
    (root / "bad.comp").write_text("#version 460\nvoid main() { undefined_thing(); }\n")
    monkeypatch.setattr(shaders, "SHADER_DIR", root)
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "cache"))
    with pytest.raises(gpu.GpuError, match="bad.comp"):
        shaders.compile_file("bad.comp")


def test_missing_compiler_with_empty_cache_says_what_to_do(tmp_path, monkeypatch):
    root = _shader_tree(tmp_path)
    monkeypatch.setattr(shaders, "SHADER_DIR", root)
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(gpu.GpuError, match="glslang-tools"):
        shaders.compile_file("fill.comp")


def test_contexts_with_scenes_do_not_leak(tmp_path):
    """50 create/render/release cycles in one process: memory flat, no object left behind
    (the validation layer reports undestroyed objects at vkDestroyDevice as errors)."""
    from harness.scene import builtin_scene, scatter_decals, scatter_lights, with_decals, with_lights
    from harness.render.frame import FrameConfig, Renderer
    scene = builtin_scene("floor", width=32, height=24)
    scene = with_lights(with_decals(scene, scatter_decals(scene, 20, seed=1)), scatter_lights(scene, 20, seed=1))

    def cycle():
        with gpu.Context(validation=True) as c:
            with Renderer(c, scene, FrameConfig()) as r:
                r.render(1)
            assert c.live_resources == 0, "the renderer left resources in its context"
            errors = list(c.validation_errors)
        assert not errors, errors[:3]

    for _ in range(5):  # warm-up: caches, JIT, allocator pools
        cycle()
    gc.collect()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(45):
        cycle()
    gc.collect()
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 64, f"peak RSS grew by {grown_mb:.0f} MB over 45 context cycles"


def test_static_data_goes_through_staging_on_a_discrete_gpu(ctx, monkeypatch):
    """On a discrete GPU array_buffer puts data in device-local memory with a staging copy; the
    path is exercised here by making lavapipe look like one."""
    monkeypatch.setattr(ctx.info, "device_type", "discrete-gpu")
    data = np.arange(4096, dtype=np.float32)
    buf = ctx.array_buffer(data)
    assert buf.bytes_ is None, "expected a device-local (unmapped) buffer"
    assert np.array_equal(buf.read(np.float32), data)
    buf.write(np.full(16, 7, np.float32), offset=64)
    assert np.array_equal(buf.read(np.float32, 16, offset=64), np.full(16, 7, np.float32))
    buf.release()


def test_carried_cache_is_used_where_there_is_no_compiler(tmp_path, monkeypatch):
    """A cache filled here serves a machine without glslang (its compiler version differs)."""
    root = _shader_tree(tmp_path)
    monkeypatch.setattr(shaders, "SHADER_DIR", root)
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "cache"))
    a = shaders.compile_file("fill.comp")
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setattr(shaders, "_compiler_version", lambda: "none")
    assert shaders.compile_file("fill.comp") == a


def test_preamble_is_version_defines_then_extensions():
    text = gpu.preamble({"B": 2, "A": True, "C": "float(0.5)", "D": False}, ["GL_EXT_ray_query", "GL_EXT_b"])
    assert text == ("#version 460\n#extension GL_GOOGLE_include_directive : require\n"
                    "#define A 1\n#define B 2\n#define C float(0.5)\n#define D 0\n"
                    "#extension GL_EXT_ray_query : require\n#extension GL_EXT_b : require\n")
    assert gpu.preamble(version="#version 450") == "#version 450\n#extension GL_GOOGLE_include_directive : require\n"


def test_compile_file_puts_the_preamble_after_the_files_version(tmp_path, monkeypatch):
    root = _shader_tree(tmp_path)
    monkeypatch.setattr(shaders, "SHADER_DIR", root)
    seen = []
    monkeypatch.setattr(shaders, "compile_source", lambda source, stage, name: seen.append((source, stage, name)))
    shaders.compile_file("fill.comp", {"N": 3})
    source, stage, name = seen[0]
    assert source.startswith(shaders.preamble({"N": 3}) + '#line 2 "fill.comp"\n#include "value.glsl"\n')
    assert (stage, name) == ("comp", "fill.comp")


def test_the_package_imports_one_way():
    """Lower modules never import higher ones: resources and commands know their context only
    as the object they were given, and only this package imports `vulkan`."""
    import ast
    import pathlib
    order = ["errors", "binding", "device", "validation", "shaders", "reflect", "resources", "commands", "context",
             "pipelines", "queries", "accel", "accel_triangles", "rt_pipeline"]
    pkg = pathlib.Path(gpu.__file__).parent
    assert sorted(p.stem for p in pkg.glob("*.py") if p.stem != "__init__") == sorted(order)
    for name in order:
        tree = ast.parse((pkg / f"{name}.py").read_text())
        rel = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 1]
        deps = {n.module for n in rel if n.module} | {a.name for n in rel if not n.module for a in n.names}
        later = deps & set(order[order.index(name):])
        assert not later, f"harness.gpu.{name} imports {sorted(later)}, which come after it"
    root = pkg.parents[1]
    for path in [*root.glob("harness/*.py"), *root.glob("techniques/*.py"), *root.glob("scripts/*.py")]:
        tree = ast.parse(path.read_text())
        mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        mods |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
        assert "vulkan" not in mods, f"{path.relative_to(root)} imports vulkan"
