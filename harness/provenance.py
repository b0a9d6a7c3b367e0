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
    """{commit, dirty, changed}: HEAD and the files that differ from it (tracked anywhere, untracked
    under CODE_DIRS); dirty is None where it cannot be told."""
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
        tracked = git("status", "--porcelain", "--untracked-files=no").stdout.splitlines()
        untracked = git("status", "--porcelain", "--untracked-files=all", "--", *CODE_DIRS).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        return {"commit": "unknown", "dirty": None, "changed": []}
    changed = sorted({ln[3:] for ln in tracked + [u for u in untracked if u.startswith("??")]})
    return {"commit": head.stdout.strip(), "dirty": bool(changed), "changed": changed[:200]}


def git_commit() -> str:
    """The commit as one string, `-dirty` appended when the tree differs from it."""
    t = tree_state()
    return t["commit"] + ("-dirty" if t["dirty"] else "")
