"""The wheel's data files. A wheel holds only packages, so the build copies what the code reads
beside the repository's Python into harness/_data (harness.paths finds it there):
  shaders/  the GLSL sources (and their includes)
  scenes/   the scene recipes (*.toml)
  spirv/    SPIR-V compiled before the build (`make spirv` fills build/spirv; the folder is
            $DECALBENCH_WHEEL_SPIRV where set), so a machine without glslang runs the defaults
  COMMIT    the commit built from, `-dirty` when the code differed from it (results name it)
Everything else is in pyproject.toml.
"""
import os
import shutil
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
CODE = ("harness", "techniques", "shaders", "scenes")


def _commit() -> str:
    def git(*a):
        return subprocess.run(["git", *a], cwd=HERE, capture_output=True, text=True).stdout.strip()
    try:
        head = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--", *CODE)
    except OSError:  # no git: an sdist unpacked elsewhere
        return ""
    return head + ("-dirty" if head and dirty else "")


class BuildWithData(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads the repository's own folders
        data = Path(self.build_lib) / "harness" / "_data"
        shutil.rmtree(data, ignore_errors=True)  # build/lib outlives a build: no stale shader
        for name, pattern in (("shaders", "*"), ("scenes", "*.toml")):
            for f in sorted((HERE / name).rglob(pattern)):
                if f.is_file():
                    dst = data / name / f.relative_to(HERE / name)
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(f, dst)
        spirv = Path(os.environ.get("DECALBENCH_WHEEL_SPIRV") or HERE / "build" / "spirv")
        modules = sorted(spirv.glob("*.spv")) if spirv.is_dir() else []
        (data / "spirv").mkdir(parents=True)
        for f in modules:
            shutil.copy2(f, data / "spirv" / f.name)
        if not modules:
            print(f"decalbench build: no prebuilt SPIR-V in {spirv} (run `make spirv`): the wheel needs "
                  "glslangValidator where it runs")
        (data / "COMMIT").write_text(_commit() + "\n")


setup(cmdclass={"build_py": BuildWithData})
