"""GLSL -> SPIR-V with a content-hash cache, and `preamble`, the one place where the head of a
generated source (#version, #defines, #extensions) is written.

The cache key covers the generated source, the defines, every file the source includes
(recursively, so an edited include can never leave a stale module), the compiler's version
and its flags. The cache lives outside the
repository ($DECALBENCH_SPIRV_CACHE, default the user's cache dir: ~/.cache/decalbench/spirv).
A machine without glslang runs from a cache filled elsewhere and carried along, or from the
SPIR-V an installed wheel carries (harness.paths.prebuilt_spirv_dir).
"""
from __future__ import annotations

import functools
import contextlib
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from harness import paths

from .errors import GpuError

SHADER_DIR = paths.shader_dir()
# SPIR-V 1.5 (Vulkan 1.2 target): the 1.3 target emits LocalSizeId, which needs maintenance4.
GLSLANG_FLAGS = ["-V", "--target-env", "vulkan1.2"]


def cache_dir() -> Path:
    d = Path(os.environ.get("DECALBENCH_SPIRV_CACHE") or paths.user_cache_dir() / "spirv")
    d.mkdir(parents=True, exist_ok=True)
    return d


@functools.lru_cache(maxsize=1)
def _compiler_version() -> str:
    exe = shutil.which("glslangValidator")
    if exe is None:
        return "none"
    out = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout
    return out.splitlines()[0] if out else "unknown"


def compiler_status() -> str:
    """One line for `decalbench doctor`: the compiler, else what runs without one."""
    prebuilt = len(list(paths.prebuilt_spirv_dir().glob("*.spv")))
    if shutil.which("glslangValidator"):
        return f"shader compiler: {_compiler_version()} ({prebuilt} prebuilt SPIR-V modules)"
    return (f"shader compiler: none; {prebuilt} prebuilt SPIR-V modules and the cache ({cache_dir()}) run, "
            "other variants need glslang (Debian/Ubuntu: apt install glslang-tools)")


_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def _includes_hash(source: str) -> str:
    """Hash of every file the source includes, recursively (resolved like glslang's -I paths).
    Only what a shader actually includes enters its key, so editing an unrelated shader does not
    invalidate it, and editing an included one always does."""
    h = hashlib.sha256()
    seen: set[Path] = set()
    todo = [source]
    while todo:
        text = todo.pop()
        for name in _INCLUDE.findall(text):
            for base in (SHADER_DIR, SHADER_DIR / "include"):
                path = base / name
                if path.is_file():
                    break
            else:
                continue  # glslang reports the missing include itself
            if path in seen:
                continue
            seen.add(path)
            body = path.read_text()
            h.update(name.encode() + b"\0" + body.encode())
            todo.append(body)
    return h.hexdigest()


_recorders: list[set] = []


@contextlib.contextmanager
def recording_sources():
    """Collects, for every shader compiled or loaded inside the block, its file and what it includes
    (by content, defines left out): what a measurement's GPU code was, for its code version."""
    keys: set[str] = set()
    _recorders.append(keys)
    try:
        yield keys
    finally:
        _recorders.remove(keys)


def compile_source(source: str, stage: str, name: str = "shader") -> bytes:
    """Compile GLSL text for `stage` (comp, vert, frag, rgen, rint, rahit, rmiss)."""
    # File name: <name>-<hash of the source and everything it includes>-<hash of the compiler>.
    # With a compiler, only its own output is used; without one (a carried cache on a GPU machine),
    # any compiler's output for exactly this source is.
    includes = _includes_hash(source)
    key = hashlib.sha256("\0".join([source, stage, includes, *GLSLANG_FLAGS]).encode()).hexdigest()[:32]
    if _recorders:  # the code, not the configuration: the file and its includes, without the defines
        f = SHADER_DIR / name
        code = f"{name}:{includes}:" + (hashlib.sha256(f.read_bytes()).hexdigest()[:16] if f.is_file() else "")
        for keys in _recorders:
            keys.add(code)
    compiler = hashlib.sha256(_compiler_version().encode()).hexdigest()[:8]
    stem = f"{name.replace('/', '_')}-{key}"
    path = cache_dir() / f"{stem}-{compiler}.spv"
    if path.exists():
        return path.read_bytes()
    exe = shutil.which("glslangValidator")
    if exe is None:
        carried = sorted(cache_dir().glob(f"{stem}-*.spv")) or sorted(paths.prebuilt_spirv_dir().glob(f"{stem}-*.spv"))
        if carried:
            return carried[0].read_bytes()
        raise GpuError(f"shader {name} (this variant) is neither prebuilt nor in the SPIR-V cache ({cache_dir()}), and "
                       "glslangValidator is not installed: install glslang (Debian/Ubuntu: apt install glslang-tools)")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / f"main.{stage}"
        src.write_text(source)
        out = Path(tmp) / "out.spv"
        res = subprocess.run([exe, *GLSLANG_FLAGS, "-I" + str(SHADER_DIR),
                              "-I" + str(SHADER_DIR / "include"), str(src), "-o", str(out)],
                             capture_output=True, text=True)
        if res.returncode != 0:
            msg = (res.stdout + res.stderr).replace(str(src), name)
            raise GpuError(f"compiling shader {name} failed:\n{msg.strip()}")
        data = out.read_bytes()
    tmp_path = path.with_suffix(f".tmp{os.getpid()}")
    tmp_path.write_bytes(data)
    os.replace(tmp_path, path)  # atomic: concurrent test workers never see half a file
    return data


def preamble(defines: Mapping[str, object] | None = None, extensions: Iterable[str] = (),
             version: str = "#version 460") -> str:
    """The head of a generated shader source: `version`, the include-directive extension, one
    `#define NAME VALUE` per entry of `defines`, then one `#extension NAME : require` per entry
    of `extensions`, in their order. Defines are sorted by name, so the text (and with it the
    cache key) does not depend on dict order; bools are written 0 / 1, which `#if` can test."""
    text = version + "\n#extension GL_GOOGLE_include_directive : require\n"
    text += "".join(f"#define {k} {int(v) if isinstance(v, bool) else v}\n" for k, v in sorted((defines or {}).items()))
    return text + "".join(f"#extension {e} : require\n" for e in extensions)


def compile_file(relpath: str, defines: dict | None = None, prelude: str = "") -> bytes:
    """Compile shaders/<relpath> with #defines (and optional extra text) inserted after #version."""
    path = SHADER_DIR / relpath
    if not path.exists():
        raise GpuError(f"shader file {path} does not exist")
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if lines and lines[0].startswith("#version"):
        version, rest = lines[0].rstrip("\n"), "".join(lines[1:])
    else:
        version, rest = "#version 460", text
    # #line keeps compiler messages pointing at the file's own line numbers.
    source = preamble(defines, version=version) + prelude + f'#line 2 "{relpath}"\n' + rest
    return compile_source(source, Path(relpath).suffix[1:], name=relpath)
