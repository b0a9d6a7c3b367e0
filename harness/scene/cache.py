"""What framing a loaded level computes (the automatic viewpoint, the measured scale, the up
axis taken), kept on disk so a second run of the same level skips it.

Choosing a viewpoint voxelizes the level and renders a few candidate views, calibrating the scale a few more:
seconds on a CPU device, every run, for the same answer. An entry is keyed on the file's
content (SHA-256), the options the answer depends on (up axis, placement mode, --camera, the
image's aspect ratio) and the source of the code that computes it, so an edited file, another
option or a changed algorithm is a miss, never a stale answer. Like the SPIR-V cache
(harness.gpu.shaders): a directory outside the repository ($DECALBENCH_SCENE_CACHE, default
the user's cache dir: ~/.cache/decalbench/scenes), one JSON file per entry with the SHA-256 of its
content, written atomically.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from harness import paths

from .camera import Camera

# The modules whose code decides the cached values: a change to any of them is a new key.
_CODE = ("placement.py", "viewpoint.py", "scene/mesh.py", "scene/up_axis.py", "scene/gltf_cameras.py", "scene/cache.py")


def cache_dir() -> Path:
    return Path(os.environ.get("DECALBENCH_SCENE_CACHE") or paths.user_cache_dir() / "scenes")


@functools.lru_cache(maxsize=32)
def _file_hash(path: str, size: int, mtime_ns: int) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_hash(path: Path) -> str:
    st = Path(path).stat()
    return _file_hash(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=1)
def _code_hash() -> str:
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for rel in _CODE:
        h.update((root / rel).read_bytes())
    return h.hexdigest()[:16]


def framing_key(path: Path, up: str, mode: str, camera: str, aspect: float) -> str:
    parts = {"file": file_hash(path), "up": up, "placement": mode, "camera": camera,
             "aspect": round(float(aspect), 6), "code": _code_hash()}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:32]


def _entry(key: str) -> Path:
    return cache_dir() / f"{key}.json"


def read(key: str) -> dict | None:
    """The stored entry, or None (missing, or not what this module wrote: see `read_checked`)."""
    return read_checked(key)[0]


def read_checked(key: str) -> tuple[dict | None, str | None]:
    """(the stored entry or None, what was wrong with the one there). An entry is kept with the
    SHA-256 of its content: one that does not match (edited to another scale or camera, cut short,
    garbage) is not an answer; it is named, removed, and computed again by the caller."""
    path = _entry(key)
    try:
        raw = path.read_bytes()
    except OSError:
        return None, None
    try:
        doc = json.loads(raw)
        ok = (isinstance(doc, dict) and isinstance(doc.get("content"), dict)
              and doc.get("sha256") == _digest(doc["content"]))
        what = "its content does not match its checksum"
    except ValueError:
        ok, what = False, "not a JSON entry"
    if ok:
        return doc["content"], None
    try:
        path.unlink()
    except OSError:
        pass
    return None, f"scene cache: {path}: {what} (edited or damaged): discarded, computed again"


def _digest(content: dict) -> str:
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def write(key: str, entry: dict) -> None:
    """Atomic: a concurrent run never reads half an entry. A cache that cannot be written is not
    an error: the run has its answer, the next one computes it again."""
    path = _entry(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"content": entry, "sha256": _digest(entry)}, sort_keys=True))
        os.replace(tmp, path)
    except OSError:
        pass


def camera_entry(cam: Camera) -> dict:
    return {"position": cam.position.tolist(), "target": cam.target.tolist(), "up": cam.up.tolist(),
            "fov_y_deg": float(cam.fov_y_deg), "near": float(cam.near), "far": float(cam.far)}


def camera_from(entry: dict, template: Camera) -> Camera:
    """A cached camera at the template's resolution."""
    import dataclasses
    return dataclasses.replace(template, position=np.array(entry["position"]), target=np.array(entry["target"]),
                               up=np.array(entry["up"]), fov_y_deg=entry["fov_y_deg"], near=entry["near"],
                               far=entry["far"])


def file_entry(path: Path) -> dict | None:
    """What was last recorded about a file whatever the options (for `decalbench scenes`)."""
    return read(f"file-{file_hash(path)[:32]}")


def record_file(path: Path, **facts) -> None:
    write(f"file-{file_hash(path)[:32]}", facts)


class Framing:
    """The cache around one run's viewpoint and scale (harness.workload.build_scene): what a previous
    run computed for the same file and options (`cached`), and what this run computed or took
    (`computed`), stored when something new was computed. `note` says when it was all cached, or
    names an entry that was discarded."""

    def __init__(self, path: Path | None, scene, *, up: str, mode: str, camera: str):
        """path: the mesh file the scene was loaded from (harness.scene.loader.scene_file), None
        for a built-in or .toml scene (nothing cached)."""
        self.path = path
        self.key = None if self.path is None else framing_key(self.path, up, mode, camera, scene.camera.aspect)
        self.cached, discarded = read_checked(self.key) if self.key else (None, None)
        self.computed: dict = {}
        self.viewpoint_line: str | None = None  # what `render` says about an automatic viewpoint
        self.note = discarded

    def camera(self, template: Camera) -> Camera | None:
        """The cached camera, or None where there is none or it is malformed (a hand-edited or
        truncated entry is a miss, computed again)."""
        if not self.cached or "camera" not in self.cached:
            return None
        try:
            cam = camera_from(self.cached["camera"], template)
            cam.validate()
        except Exception:
            self.cached = None
            return None
        return cam

    def viewpoint(self) -> str | None:
        """The cached line about the automatic viewpoint (which kind of scene, and why)."""
        v = (self.cached or {}).get("viewpoint")
        return v if isinstance(v, str) and v.startswith("viewpoint: ") else None

    def scale(self) -> float | None:
        v = (self.cached or {}).get("scale")
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0
        return float(v) if ok else None

    def store(self, scene) -> None:
        if self.key is None or not self.computed:
            return
        if self.cached and all(k in self.cached for k in self.computed):
            self.note = f"framing: {' and '.join(self.computed)} from the scene cache ({cache_dir()})"
            return
        entry = dict(self.cached or {})
        if "camera" in self.computed:
            entry["camera"] = camera_entry(self.computed["camera"])
        if "scale" in self.computed:
            entry["scale"] = float(self.computed["scale"])
        if self.viewpoint_line:
            entry["viewpoint"] = self.viewpoint_line
        write(self.key, entry)
        up = next((n[len("up: "):] for n in scene.notes if n.startswith("up: ")), None)
        record_file(self.path, **({"scale": entry["scale"]} if "scale" in entry else {}), **({"up": up} if up else {}))
