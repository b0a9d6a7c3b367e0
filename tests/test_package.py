"""The installed package finds its files in itself: shaders, scene recipes and prebuilt SPIR-V
in harness/_data (copied there by the wheel's build), its commit there, caches under the user's
cache dir, nothing from beside the repository. Here the installed layout is faked by pointing
harness.paths at a folder; scripts/wheel_check.sh checks a real wheel."""
import shutil
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import pytest
from setuptools import find_namespace_packages

from harness import paths, provenance
from harness.gpu import GpuError, shaders
from harness.scene import catalog, loader

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """harness/_data as a wheel lays it out, and no checkout around the code."""
    data = tmp_path / "_data"
    (data / "spirv").mkdir(parents=True)
    shutil.copytree(ROOT / "scenes", data / "scenes")
    monkeypatch.setattr(paths, "DATA", data)
    monkeypatch.setattr(paths, "repository", lambda: None)
    return data


def test_every_python_folder_is_a_package_of_the_wheel():
    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    found = set(find_namespace_packages(str(ROOT), include=find["include"], exclude=find.get("exclude", ())))
    for top in ("harness", "techniques"):
        for d in [ROOT / top, *(p for p in (ROOT / top).rglob("*") if p.is_dir())]:
            if d.name != "__pycache__" and (any(d.glob("*.py")) or any(d.glob("*.toml"))):
                assert ".".join(d.relative_to(ROOT).parts) in found, f"{d.relative_to(ROOT)} is not in the wheel"


def test_every_report_template_is_package_data_of_the_wheel():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["harness.report"]
    base = ROOT / "harness" / "report"
    files = [p.relative_to(base).as_posix() for p in (base / "templates").iterdir() if p.is_file()]
    assert files and all(any(fnmatch(f, pat) for pat in patterns) for f in files), (files, patterns)


def test_packaged_folders_come_before_the_checkouts(installed):
    assert paths.scene_recipe_dir() == installed / "scenes"
    assert paths.shader_dir() == ROOT / "shaders"  # the fake wheel has no shaders/: the checkout's


def test_a_shipped_scene_recipe_resolves_from_any_directory(installed, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert loader.resolve_scene_path("scenes/sponza.toml") == installed / "scenes" / "sponza.toml"
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "sponza.toml").write_text("base = 'floor'\n")
    assert loader.resolve_scene_path("scenes/sponza.toml") == Path("scenes/sponza.toml")  # the user's own wins


def test_an_installed_package_looks_for_no_shared_scenes(installed, monkeypatch):
    monkeypatch.delenv("DECALBENCH_SCENES", raising=False)
    assert catalog.scene_dirs() == [paths.fetched_scene_dir()]  # only what `scenes --fetch` downloaded


def test_an_installed_package_names_the_commit_it_was_built_from(installed):
    assert provenance.tree_state() == {"commit": "unknown", "dirty": None, "changed": []}
    (installed / "COMMIT").write_text("0123abcd-dirty\n")
    assert provenance.tree_state() == {"commit": "0123abcd", "dirty": True, "changed": []}


def test_caches_go_under_the_users_cache_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("DECALBENCH_SPIRV_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert shaders.cache_dir() == tmp_path / "xdg" / "decalbench" / "spirv"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert paths.user_cache_dir() == tmp_path / "home" / ".cache" / "decalbench"


def _fill_shader(tmp_path) -> Path:
    root = tmp_path / "shaders"
    root.mkdir()
    (root / "fill.comp").write_text("#version 460\nlayout(local_size_x = 1) in;\n"
                                    "layout(std430, binding = 0) buffer B { float x[]; };\nvoid main() { x[0] = 1.0; }\n")
    return root


def test_prebuilt_spirv_runs_without_a_compiler(installed, tmp_path, monkeypatch):
    monkeypatch.setattr(shaders, "SHADER_DIR", _fill_shader(tmp_path))
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "build-cache"))
    built = shaders.compile_file("fill.comp")  # what `make spirv` leaves for the wheel
    for f in (tmp_path / "build-cache").iterdir():
        shutil.move(f, installed / "spirv" / f.name)
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setattr(shaders, "_compiler_version", lambda: "none")
    assert shaders.compile_file("fill.comp") == built
    assert "none; 1 prebuilt" in shaders.compiler_status()


def test_a_variant_not_prebuilt_without_a_compiler_is_one_line_naming_glslang(installed, tmp_path, monkeypatch):
    monkeypatch.setattr(shaders, "SHADER_DIR", _fill_shader(tmp_path))
    monkeypatch.setenv("DECALBENCH_SPIRV_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(GpuError) as e:
        shaders.compile_file("fill.comp", defines={"VARIANT": 2})
    assert "\n" not in str(e.value) and "fill.comp" in str(e.value) and "glslang" in str(e.value)


def _version(capsys) -> list[str]:
    from harness.cli import main
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code in (0, None)
    out = capsys.readouterr()
    assert out.err == ""
    return out.out.splitlines()


def test_version_names_the_checkout_and_its_commit(capsys):
    import subprocess
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    name, commit, where = _version(capsys)
    assert name == f"decalbench {version}"
    assert commit.startswith(f"commit: {head}") if head else commit.startswith("commit: ")
    assert where == f"running from: {ROOT} (a checkout)"


def test_version_of_an_installed_package_names_the_commit_it_was_built_from(installed, capsys):
    from importlib import metadata
    (installed / "COMMIT").write_text("0123abcd-dirty\n")
    name, commit, where = _version(capsys)
    assert name == f"decalbench {metadata.version('decalbench')}"
    assert commit == "commit: 0123abcd (dirty)"
    assert where == f"running from: {ROOT / 'harness'} (an installed package)"
