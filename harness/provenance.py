"""Which code measured a result: the commit, and whether the tree differed from it. Untracked
files count where they change what is measured (a new technique is an untracked file until it is
committed). A snapshot without .git (scripts/pack_offline.sh) names its commit in a COMMIT file,
and so does an installed wheel (harness.paths.build_commit)."""
from __future__ import annotations

import subprocess
from pathlib import Path

from harness import paths

ROOT = Path(__file__).resolve().parent.parent
CODE_DIRS = ("harness", "techniques", "shaders")


def tree_state() -> dict:
    """{commit, dirty, changed}: HEAD and the files that differ from it (tracked anywhere but
    results/, untracked under CODE_DIRS); dirty is None where it cannot be told."""
    if not (ROOT / ".git").exists() and (ROOT / "COMMIT").is_file():
        return {"commit": (ROOT / "COMMIT").read_text().strip() or "unknown", "dirty": False, "changed": []}
    if paths.repository() is None:
        # Installed: ROOT is site-packages, and git there would name whatever repository holds
        # the venv. The build recorded its commit (a tree that differed from it as -dirty).
        commit = paths.build_commit()
        if commit is None:
            return {"commit": "unknown", "dirty": None, "changed": []}
        return {"commit": commit.removesuffix("-dirty"), "dirty": commit.endswith("-dirty"), "changed": []}

    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, timeout=20)
    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": "unknown", "dirty": None, "changed": []}
        # results/ holds what runs write, not code that measures: a run into a committed results
        # folder changes tracked files there, and must not mark its own rows as measured by a
        # changed tree.
        tracked = git("status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)results").stdout.splitlines()
        untracked = git("status", "--porcelain", "--untracked-files=all", "--", *CODE_DIRS).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "dirty": None, "changed": []}
    changed = sorted({ln[3:] for ln in tracked + [u for u in untracked if u.startswith("??")]})
    return {"commit": head.stdout.strip(), "dirty": bool(changed), "changed": changed[:200]}


def git_commit() -> str:
    """The commit as one string, `-dirty` appended when the tree differs from it."""
    t = tree_state()
    return t["commit"] + ("-dirty" if t["dirty"] else "")


def package_version() -> str:
    """The version of the code that runs: a checkout's pyproject.toml (the environment's installed
    metadata may be another checkout's), else the installed distribution's."""
    repo = paths.repository()
    if repo is not None:
        import tomllib
        try:
            return tomllib.loads((repo / "pyproject.toml").read_text())["project"]["version"]
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            return "unknown"
    return _package("decalbench")


def version_lines() -> list[str]:
    """What `decalbench --version` says: the version, the commit and the folder the code runs
    from, so a report of a problem names the code that showed it."""
    t = tree_state()
    changed = ": " + ", ".join(t["changed"][:4]) + (" ..." if len(t["changed"]) > 4 else "") if t["changed"] else ""
    dirty = {True: f" (dirty{changed})", False: "", None: " (whether the tree differs from it is unknown)"}[t["dirty"]]
    repo = paths.repository()
    where = f"{repo} (a checkout)" if repo is not None else f"{Path(__file__).resolve().parent} (an installed package)"
    return [f"decalbench {package_version()}", f"commit: {t['commit']}{dirty}", f"running from: {where}"]


def _cpu_model() -> str:
    import platform
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _os_name() -> str:
    import platform
    try:
        for line in Path("/etc/os-release").read_text().splitlines():
            if line.startswith("PRETTY_NAME="):
                return line.split("=", 1)[1].strip().strip('"') + f" ({platform.release()})"
    except OSError:
        pass
    return platform.platform()


def _package(name: str) -> str:
    from importlib import metadata
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_info(ctx=None) -> dict:
    """What measured a result, beside the commit (pytest-benchmark's machine_info and
    commit_info, asv's machine.json): the device and driver, the host's CPU, OS and Python, the
    numpy and `vulkan` package versions, the Vulkan loader and layers, and the tree state."""
    import os
    import platform
    import socket
    import sys

    import numpy as np

    from harness import gpu
    info = {"host": socket.gethostname(), "cpu": _cpu_model(), "cpu_count": os.cpu_count(), "os": _os_name(),
            "python": sys.version.split()[0], "numpy": np.__version__, "vulkan_package": _package("vulkan"),
            "machine": platform.machine()}
    stack = gpu.stack_versions()
    info["vulkan_loader"] = stack["loader"]
    info["vulkan_layers"] = stack["layers"]
    if ctx is not None:
        i = ctx.info
        info.update(device=i.name, driver=f"{i.driver_name} {i.driver_info}".strip(), api_version=i.api_version,
                    device_type=i.device_type, validation=bool(ctx.validation))
    tree = tree_state()
    info.update(commit=tree["commit"], dirty=tree["dirty"], changed=tree["changed"])
    return info


def machine_lines(info: dict) -> list[str]:
    """The identity of a run in two lines a table carries at its head."""
    tree = info["commit"][:12] + (" (dirty: " + ", ".join(info["changed"][:4])
                                  + (" ..." if len(info["changed"]) > 4 else "") + ")" if info["dirty"] else "")
    layers = ", ".join(f"{k} {v.split(' /')[0]}" for k, v in info["vulkan_layers"].items()) or "no layers"
    return [f"machine: {info['host']}, {info['cpu']} x{info['cpu_count']}, {info['os']}; Python {info['python']}, "
            f"numpy {info['numpy']}, vulkan {info['vulkan_package']}; Vulkan loader {info['vulkan_loader']} ({layers})",
            f"code: commit {tree}"]
