"""Where the files the code reads besides its Python are: the GLSL shaders, the scene recipes
(scenes/*.toml), the prebuilt SPIR-V, and the user's cache.

In a checkout they are the repository's own folders. A wheel holds only packages, so the build
(setup.py) copies them into harness/_data; an installed decalbench finds them there, wherever
the command runs from. Nothing here imports the rest of the project: harness.gpu and
harness.scene use it.
"""
from __future__ import annotations

import os
from pathlib import Path

HERE = Path(__file__).resolve().parent
# What the build copies into the package; absent in a checkout.
DATA = HERE / "_data"


def repository() -> Path | None:
    """The checkout this code runs from, or None for an installed package."""
    root = HERE.parent
    return root if (root / "pyproject.toml").is_file() and (root / "shaders").is_dir() else None


def _data_or_repo(name: str) -> Path:
    # The packaged copy first: an installed package's parent folder is site-packages, where a
    # folder of that name would belong to some other distribution.
    packaged = DATA / name
    return packaged if packaged.is_dir() else HERE.parent / name


def shader_dir() -> Path:
    return _data_or_repo("shaders")


def scene_recipe_dir() -> Path:
    return _data_or_repo("scenes")


def prebuilt_spirv_dir() -> Path:
    """SPIR-V compiled when the wheel was built (empty or absent in a checkout)."""
    return DATA / "spirv"


def build_commit() -> str | None:
    """The commit an installed package was built from (written by the build), else None."""
    f = DATA / "COMMIT"
    return f.read_text().strip() or None if f.is_file() else None


def user_cache_dir() -> Path:
    """$XDG_CACHE_HOME/decalbench, default ~/.cache/decalbench (the XDG base directory rule)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "decalbench"


def fetched_scene_dir() -> Path:
    """Where `decalbench scenes --fetch` puts the scenes it downloads, one folder each (apart
    from the scene cache's folder, whose JSON facts are rebuilt at will: these files are not)."""
    return user_cache_dir() / "fetched-scenes"
