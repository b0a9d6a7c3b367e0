"""The host/GPU contract: the committed shaders/include/contract.glsl is what harness.gen_contract
generates from the Python declarations today, no shader defines one of its macros again, and the
compiled shaders agree with the host layouts (harness.layout): every struct's members, offsets,
sizes and array strides (what glslang made of the generated text), set 0's bindings and
descriptor kinds; and no shader writes a number the host owns (an image format, a workgroup size
the host dispatches with) as a literal. The other sets' numbers are the shaders' own: the host
binds by the GLSL names the reflected SPIR-V declares, and a name no shader declares, or a
declared binding left unbound, is an error naming who binds, the shader and the name. Compiles
with glslang only (no Vulkan device)."""
from __future__ import annotations

import re

import numpy as np
import pytest

from harness import gpu
from harness.gpu.reflect import BindingError, Member, declared_set, reflect, resolve
from harness.gpu.shaders import SHADER_DIR
from harness import gen_contract, layout
from harness.render import gpu_motion
from techniques import as_boxes, gpu_sort
from harness.render.frame import shading_source

BASE = {"BLEND_MODE": 0, "FALLOFF": 1, "COUNTERS": 1, "DECAL_LAYERS": 4}
# Shading passes as the renderer composes them: between them every gather, both descriptor
# sets of the techniques, and every binding of set 0 (the visibility buffer, reflections).
SHADING = {
    "implicit-grid decals with mapped bits, z-binning lights, deferred": (
        ("decals/implicit_grid.glsl", "lights/zbinning.glsl"),
        {"SHADE_PATH": 0, "REFLECTIONS": 0, "DECAL_BITS_MAPPED": 1}, []),
    "z-binning decals, implicit-grid lights, visibility buffer, reflections": (
        ("decals/zbinning.glsl", "lights/implicit_grid.glsl"),
        {"SHADE_PATH": 2, "REFLECTIONS": 1, "DECALS_AT_HITS": 0, "LIGHTS_AT_HITS": 1, "REFL_RT_PIPELINE": 0},
        ["GL_EXT_ray_query"]),
    "clustered decals and lights, deferred": (
        ("decals/clustered.glsl", "lights/clustered.glsl"), {"SHADE_PATH": 0, "REFLECTIONS": 0}, []),
    "tiled decals and lights, deferred": (
        ("decals/tiled.glsl", "lights/tiled.glsl"), {"SHADE_PATH": 0, "REFLECTIONS": 0}, []),
}
BUILDS = ("implicit_grid_build.comp", "zbinning_build.comp", "clustered_bin.comp", "tiled_cull.comp")


@pytest.fixture(scope="module")
def modules() -> dict:
    out = {}
    for name, (gathers, defs, exts) in SHADING.items():
        out[name] = reflect(gpu.compile_source(shading_source({**BASE, **defs}, exts, gathers), "comp", "layout-probe"))
    for build in BUILDS:
        for kind in (0, 1):
            defs = {**BASE, "ITEM_KIND": kind, "STAGE": 2, "ITEM_MAPPED": 1}
            out[f"{build} kind {kind}"] = reflect(gpu.compile_file(build, defs))
    for name in gpu_sort.SHADERS:
        out[name] = reflect(gpu.compile_file(name))
    for kind in (0, 1):
        out[f"{gpu_motion.SHADER} kind {kind}"] = reflect(gpu.compile_file(gpu_motion.SHADER, {"ITEM_KIND": kind}))
    out[f"{gpu_motion.SHADER} re-placing"] = reflect(gpu.compile_file(gpu_motion.SHADER, {"ITEM_KIND": 0, "REPLACE": 1}))
    for kind, layout_id in ((0, 0), (0, 1), (1, 0)):
        for stage in range(len(as_boxes.STAGES)):
            defs = {**BASE, "ITEM_KIND": kind, "LAYOUT": layout_id, "STAGE": stage}
            out[f"{as_boxes.SHADER} kind {kind} layout {layout_id} stage {stage}"] = reflect(
                gpu.compile_file(as_boxes.SHADER, defs))
    return out


def host_members(dtype: np.dtype) -> tuple[Member, ...]:
    fields = sorted(dtype.fields.items(), key=lambda kv: kv[1][1])
    return tuple(Member(name, off, sub.itemsize, sub.base.kind) for name, (sub, off) in fields)


def layout_mismatches(name: str, dtype: np.dtype, modules: dict) -> list[str]:
    """What the compiled modules declare differently from `dtype` for GLSL struct `name`."""
    out = []
    want = host_members(dtype)
    for where, m in modules.items():
        for got in m.structs.get(name, []):
            if got != want:
                out.append(f"{name} in {where}: GLSL {got} != host {want}")
            size = max(x.offset + x.size for x in got)
            if size != dtype.itemsize:
                out.append(f"{name} in {where}: GLSL size {size} != host itemsize {dtype.itemsize}")
        for stride in m.array_strides.get(name, ()):
            if stride != dtype.itemsize:
                out.append(f"{name}[] in {where}: array stride {stride} != host itemsize {dtype.itemsize}")
    return out


@pytest.mark.parametrize("name", sorted(layout.GLSL_STRUCTS))
def test_struct_matches_glsl(modules, name):
    assert any(name in m.structs for m in modules.values()), f"no compiled shader declares struct {name}"
    assert layout_mismatches(name, layout.GLSL_STRUCTS[name], modules) == []


def test_a_changed_field_is_caught(modules):
    """The check itself can fail: a Decal with its info words moved, or a light 4 bytes longer."""
    d = layout.DECAL.descr
    moved = np.dtype([d[0], d[4], d[1], d[2], d[3]])
    assert any("Decal in" in e for e in layout_mismatches("Decal", moved, modules))
    longer = np.dtype(layout.LIGHT.descr + [("extra", "<f4")])
    assert any("stride 32 != host itemsize 36" in e for e in layout_mismatches("Light", longer, modules))


def test_frame_bindings_match_glsl(modules):
    seen = {}
    for where, m in modules.items():
        # frame-free utilities: their set 0 is their own buffers
        if where in gpu_sort.SHADERS or where.startswith(gpu_motion.SHADER):
            continue
        for (s, b), (kind, name) in m.bindings.items():
            if s == 0:
                seen.setdefault(b, set()).add((kind, name, where))
    assert set(seen) == set(layout.FRAME_SET), "bindings of set 0 declared in GLSL but not on the host, or unused"
    for b, found in seen.items():
        assert {(k, n) for k, n, _ in found} == {layout.FRAME_SET[b]}, f"binding {b}: {found}"


def test_contract_is_current():
    """The committed include, byte for byte, is what the declarations generate now."""
    committed = gen_contract.output_path().read_bytes()
    assert committed == gen_contract.render().encode(), (
        f"shaders/{gen_contract.OUTPUT.as_posix()} is stale: run `{gen_contract.COMMAND}` and commit it")


def test_a_stale_contract_is_caught(tmp_path, monkeypatch, capsys):
    """--check fails on a stale include and names the command; writing it makes it pass."""
    out = tmp_path / "contract.glsl"
    out.write_text(gen_contract.render().replace("#define MAX_LAYERS", "#define MAX_LAYERS 1 //"))
    monkeypatch.setattr(gen_contract, "output_path", lambda: out)
    assert gen_contract.main(["--check"]) == 1
    assert gen_contract.COMMAND in capsys.readouterr().err
    assert gen_contract.main([]) == 0 and gen_contract.main(["--check"]) == 0


def _shader_texts():
    """(path under shaders/, text) of every shader file but the generated include."""
    for path in sorted(SHADER_DIR.rglob("*")):
        if path.is_file() and path.name != gen_contract.OUTPUT.name:
            yield path.relative_to(SHADER_DIR).as_posix(), path.read_text()


def test_no_shader_defines_a_contract_macro_again():
    """A number the contract owns is written nowhere else: no shader #defines one of its macros."""
    own = set(re.findall(r"^#define (\w+) ", gen_contract.render(), re.M)) - {"CONTRACT_GLSL"}
    assert [f"{name}: {m}" for name, text in _shader_texts()
            for m in re.findall(r"^\s*#\s*define\s+(\w+)", text, re.M) if m in own] == []


def test_frame_image_formats_are_the_storage_images():
    """Every storage image of set 0 has its one format, which harness.gpu can make."""
    images = {name for kind, name in layout.FRAME_SET.values() if kind == "storage_image"}
    assert set(layout.FRAME_IMAGE_FORMATS) == images
    assert set(layout.FRAME_IMAGE_FORMATS.values()) <= set(gpu.resources.FORMATS)


# An image format qualifier: GLSL's names (rgba16f, r32ui, rgba8_snorm, ...).
_FORMAT_LITERAL = re.compile(r"layout\s*\([^)]*\b(?:rgba|rg|r)(?:8|16|32)(?:f|i|ui|_snorm)?\b[^)]*\)")


def test_no_shader_writes_an_image_format():
    """The host makes the images: a shader names their formats by the contract's FORMAT_ macros."""
    assert [f"{name}: {m}" for name, text in _shader_texts() for m in _FORMAT_LITERAL.findall(text)] == []


# Compute shaders whose workgroup size the host never computes with: tiled_cull.comp runs one
# workgroup per screen tile, its size that of its shared-memory chunks.
OWN_WORKGROUP = {"tiled_cull.comp"}


def test_no_shader_writes_a_workgroup_size():
    """Where the host divides work into workgroups, the shader's size is a contract macro."""
    literal = re.compile(r"local_size_[xyz]\s*=\s*\d")
    assert [name for name, text in _shader_texts() if literal.search(text) and name not in OWN_WORKGROUP] == []


# -- sets 1 and 2, and the utilities' own set 0: bound by name ------------------------------------
CLUSTER_NAMES = {"ClusterGridBlock": "grid", "ClusterCounts": "counts", "ClusterLists": "lists"}


@pytest.fixture(scope="module")
def cluster_shaders() -> dict:
    return {"clustered_bin.comp": gpu.compile_file("clustered_bin.comp", {"ITEM_KIND": 0}),
            "clustered_sort.comp": gpu.compile_file("clustered_sort.comp", {"SORT_LARGE": 0})}


def test_a_set_is_found_by_name(cluster_shaders):
    """Binding numbers and kinds come from the shaders; resources go where their names are."""
    declared = declared_set("decals/clustered", cluster_shaders, 1)
    assert {n: (d.binding, d.kind) for n, d in declared.items()} == {
        "ClusterGridBlock": (0, "uniform_buffer"), "ClusterCounts": (1, "storage_buffer"),
        "ClusterLists": (2, "storage_buffer")}
    assert declared["ClusterCounts"].shaders == tuple(cluster_shaders)
    assert resolve("decals/clustered", declared, 1, CLUSTER_NAMES, tuple(cluster_shaders)) == {
        0: "grid", 1: "counts", 2: "lists"}


def test_a_name_the_shader_does_not_declare_is_an_error(cluster_shaders):
    declared = declared_set("decals/clustered", cluster_shaders, 1)
    with pytest.raises(BindingError) as e:
        resolve("decals/clustered", declared, 1, {**CLUSTER_NAMES, "ClusterHeads": "heads"}, tuple(cluster_shaders))
    message = str(e.value)
    assert all(s in message for s in ("decals/clustered", "'ClusterHeads'", "clustered_bin.comp", "set 1"))


def test_a_declared_binding_left_unbound_is_an_error(cluster_shaders):
    declared = declared_set("decals/clustered", cluster_shaders, 1)
    partial = {k: v for k, v in CLUSTER_NAMES.items() if k != "ClusterLists"}
    with pytest.raises(BindingError) as e:
        resolve("decals/clustered", declared, 1, partial, tuple(cluster_shaders))
    message = str(e.value)
    assert all(s in message for s in ("decals/clustered", "'ClusterLists'", "binding 2", "clustered_sort.comp"))


def test_shaders_sharing_a_set_must_agree():
    """One resource, one name: two shaders naming one binding differently cannot share a set."""
    shaders = {"clustered_bin.comp": gpu.compile_file("clustered_bin.comp", {"ITEM_KIND": 0}),
               "tiled_cull.comp": gpu.compile_file("tiled_cull.comp", {"ITEM_KIND": 0})}
    with pytest.raises(BindingError, match="decals/x: tiled_cull.comp and clustered_bin.comp declare set 1"):
        declared_set("decals/x", shaders, 1)


def test_only_set_0_of_the_frame_is_numbered_on_the_host():
    """Every other descriptor set is laid out from the shaders (SetLayout.declared): no host code
    outside harness.gpu builds one from binding numbers but the frame's set 0, which
    harness.layout.FRAME_SET owns and contract.glsl names."""
    root = SHADER_DIR.parent
    numbered = [p.relative_to(root).as_posix() for d in ("harness", "techniques", "examples")
                for p in sorted((root / d).rglob("*.py")) if "gpu.SetLayout(" in p.read_text()]
    assert numbered == ["harness/render/frame.py"]
