"""Shards of a sweep and sweeps over several devices.

A shard K/N is the points whose point_id hashes to K-1 modulo N. The point_id already names a
point by its parameters alone, so a point keeps its shard when axis values are added, removed
or reordered, and on resume; every point is in exactly one shard of N.

`--devices`: one worker process per Vulkan device of the host (a device is never shared by two
processes, so two measurements never run on one GPU at once); each worker runs one shard into
its own folder with its rounds interleaved as in any sweep, and the folders are merged into
--out at the end (harness/sweep/devices.py runs them, harness/sweep/merge.py merges)."""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from harness.point import Point
from .spec import Spec, SweepError

Shard = tuple[int, int]


def parse_shard(text: str, flag: str = "--shard") -> Shard:
    """`K/N` -> (K, N), K in 1..N."""
    parts = str(text).split("/")
    try:
        k, n = (int(v) for v in parts)
    except ValueError:
        raise SweepError(f"{flag} {text!r}: expected K/N with whole numbers, e.g. 1/4") from None
    if n < 1:
        raise SweepError(f"{flag} {text}: N must be >= 1")
    if not 1 <= k <= n:
        raise SweepError(f"{flag} {text}: K must be in 1..{n}")
    return k, n


def shard_of(pid: str, n: int) -> int:
    """The shard (1..n) of a point: a hash of its point_id, not its place in the spec."""
    return int.from_bytes(hashlib.sha1(pid.encode()).digest()[:8], "big") % n + 1


def in_shard(pid: str, shard: Shard | None) -> bool:
    return shard is None or shard_of(pid, shard[1]) == shard[0]


def select(points: list[Point], shard: Shard | None) -> list[Point]:
    return [p for p in points if in_shard(p.point_id, shard)]


def spec_hash(spec: Spec, points: list[Point] | None = None) -> str:
    """What makes folders shards of one sweep: its name, protocol and set of point ids (not the
    order of axis values, nor the file it was read from)."""
    ids = sorted(p.point_id for p in (points if points is not None else spec.points()))
    text = json.dumps({"name": spec.name, "protocol": spec.protocol, "points": ids}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def shard_text(shard) -> str:
    return "unsharded" if not shard else f"{shard[0]}/{shard[1]}"


def check_folder_shard(out: Path, old: dict, shard: Shard | None):
    """A folder holds one shard for good: resuming it as another (or as the whole sweep) would
    drop the rows of the points that are not in the new one."""
    if not old.get("spec"):
        return
    if old.get("merged"):
        raise SweepError(f"{out}: a merged folder (decalbench merge): run shards into folders of their own "
                         "and merge them again")
    had = tuple(old["shard"]) if old.get("shard") else None
    if had != (tuple(shard) if shard else None):
        def what(s):
            return f"shard {shard_text(s)}" if s else "the whole (unsharded) sweep"
        raise SweepError(f"{out}: holds {what(had)}, not {what(shard)}: rerun with "
                         f"{'--shard ' + shard_text(had) if had else 'no --shard'} or use another --out")


# -- several devices of one host -----------------------------------------------------------------------
def pick_devices(text: str, names: list[str]) -> list[int]:
    """`all`, or a comma list of indices (in list_devices() order) and name substrings (each
    taking every device whose name holds it), without repeats."""
    if not names:
        raise SweepError("--devices: no Vulkan device on this host")
    if text.strip().lower() == "all":
        return list(range(len(names)))
    listing = ", ".join(f"{i} {n!r}" for i, n in enumerate(names))
    out: list[int] = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            raise SweepError(f"--devices {text!r}: an empty entry; expected all or e.g. 0,1")
        if item.isdigit():
            hits = [int(item)] if int(item) < len(names) else []
        else:
            hits = [i for i, n in enumerate(names) if item.lower() in n.lower()]
        if not hits:
            raise SweepError(f"--devices {text}: {item!r} matches no device; devices: {listing}")
        out += [i for i in hits if i not in out]
    return out


def device_selector(i: int, names: list[str]) -> str:
    """The --device value that opens device i in a worker: its name where no other device shares
    it (robust to enumeration order), else its index."""
    return names[i] if names.count(names[i]) == 1 else f"@{i}"


def assign_shards(indices: list[int], shard: Shard | None = None) -> list[tuple[int, Shard]]:
    """(device index, shard) per device. Shard K/N split over D devices: device j runs
    (K + N*j)/(N*D), whose points are exactly those of K/N with (hash mod N*D) // N == j."""
    k, n = shard or (1, 1)
    d = len(indices)
    return [(dev, (k + n * j, n * d)) for j, dev in enumerate(indices)]


def worker_folder(out: Path, shard: Shard) -> Path:
    return out / f"shard-{shard[0]}-of-{shard[1]}"


def worker_command(a, shard: Shard, selector: str, folder: Path) -> list[str]:
    cmd = [sys.executable, "-m", "harness.cli", "sweep", str(a.spec), "--shard", f"{shard[0]}/{shard[1]}",
           "--device", selector, "--out", str(folder), "--no-progress", "--no-plots"]
    for flag in ("rounds", "frames", "max_tasks"):
        v = getattr(a, flag, None)
        if v is not None:
            cmd += [f"--{flag.replace('_', '-')}", str(v)]
    return cmd


def package_root() -> str:
    """The folder that holds this harness package."""
    return str(Path(__file__).resolve().parents[2])


def package_env() -> dict:
    """The environment of a child process that imports this very harness (not another install)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = package_root() + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env
