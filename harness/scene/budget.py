"""Host memory for placing decals and lights: a count is checked against what the host has
before anything is allocated, so a count too large for the machine fails in an instant with a
message instead of growing until the kernel kills the process.

The renderer checks the device side later (its storage-buffer range per decal); this is the
host side, which comes first: scattering draws twice the count in float64 surface samples
(visible_only oversamples, then rejects) and builds float64 frames before the float32 result.
"""

from __future__ import annotations

import os

from .validation import SceneError

# Peak host bytes per item while scattering, measured with tracemalloc on the built-in floor and
# arena scenes at 1e5 and 1e6 items: ~320 B per decal (scatter_decals) and ~240 B per light
# (scatter_lights), nearly independent of the count. Rounded up for scenes that reject more
# samples (the batch after the first may oversample further).
BYTES_PER_DECAL = 400
BYTES_PER_LIGHT = 300


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _read_int(path: str) -> int | None:
    try:
        with open(path) as f:
            text = f.read().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # "max": no limit


def _status_bytes(key: str) -> int | None:
    """A size from /proc/self/status (VmSize: address space, VmData: data and private mappings)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def available_memory() -> tuple[int | None, str]:
    """(bytes a new allocation can get, what bounds it): the least of the host's available
    memory, the cgroup's memory limit and the process's address-space and data-size limits;
    (None, "") when none of them can be read."""
    found: list[tuple[int, str]] = []
    avail = _meminfo_available()
    if avail is not None:
        found.append((avail, "MemAvailable"))
    else:
        try:
            found.append((os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "free pages"))
        except (ValueError, OSError, AttributeError):
            pass
    limit, used = _read_int("/sys/fs/cgroup/memory.max"), _read_int("/sys/fs/cgroup/memory.current")
    if limit is not None and used is not None:
        found.append((max(0, limit - used), "cgroup memory.max"))
    try:
        import resource
        for rlimit, key, what in ((resource.RLIMIT_AS, "VmSize", "address-space limit"),
                                  (resource.RLIMIT_DATA, "VmData", "data-size limit")):
            soft, _ = resource.getrlimit(rlimit)
            size = _status_bytes(key)
            if soft != resource.RLIM_INFINITY and size is not None:
                found.append((max(0, soft - size), what))
    except (ImportError, OSError, ValueError):
        pass
    if not found:
        return None, ""
    return min(found)


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"


def check_scatter_memory(label: str, decals: int = 0, lights: int = 0) -> None:
    """SceneError when placing `decals` decals and `lights` lights needs more host memory than
    is available. `label` names the count(s) as the caller's user wrote them (a flag, a key)."""
    need = max(0, decals) * BYTES_PER_DECAL + max(0, lights) * BYTES_PER_LIGHT
    if need < 64 << 20:  # small counts: not worth reading /proc
        return
    avail, source = available_memory()
    if avail is None or need <= avail:
        return
    per = [f"{b} B per {what}" for n, b, what in ((decals, BYTES_PER_DECAL, "decal"),
                                                  (lights, BYTES_PER_LIGHT, "light")) if n > 0]
    raise SceneError(f"{label}: placing them needs about {_size(need)} of host memory ({', '.join(per)}), "
                     f"{_size(avail)} available ({source}); use a smaller count")
