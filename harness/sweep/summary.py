"""What a sweep tells the user on screen: which points cannot run and why (at the start), and at
the end the count of points per outcome with the first reason of each, every warning once, and
the fastest configuration per workload."""
from __future__ import annotations

import shutil
from collections import Counter

import numpy as np

from harness.point import Point

# What describes a workload (the work to do) as opposed to the configuration that does it.
WORKLOAD_KEYS = ("scene", "resolution", "decals", "decal_size", "layers", "rotation_deg", "lights",
                 "light_intensity", "tau", "moving", "spawn_per_frame", "camera")
SHOWN = 3  # names of points per reason, before "and N more"


def outcome(status: str) -> str:
    """ok, unsupported, skipped, failed or pending: the first word of a point's status."""
    word = (status or "pending").split(":", 1)[0].strip()
    return word if word in ("ok", "unsupported", "skipped", "failed") else "pending"


def cannot_run(points: list[Point], reasons: dict[str, str], label) -> list[str]:
    """Lines naming the points that cannot run here, grouped by reason."""
    by_reason: dict[str, list[str]] = {}
    for p in points:
        r = reasons.get(p.point_id)
        if r:
            by_reason.setdefault(r, []).append(label(p))
    lines = []
    for r, names in by_reason.items():
        more = f" and {len(names) - SHOWN} more" if len(names) > SHOWN else ""
        lines.append(f"  {len(names)} {r} ({'; '.join(names[:SHOWN])}{more})")
    return lines


def summary(points: list[Point], info: dict[str, dict], samples: list[tuple], label) -> list[str]:
    """The end of a sweep: outcomes, warnings once each, the fastest configuration per workload."""
    counts = Counter(outcome(info.get(p.point_id, {}).get("status", "")) for p in points)
    lines = ["summary: " + ", ".join(f"{counts[k]} {k}" for k in ("ok", "unsupported", "skipped", "failed", "pending")
                                     if counts[k])]
    for kind in ("failed", "unsupported", "skipped"):
        first = next((info[p.point_id]["status"] for p in points
                      if outcome(info.get(p.point_id, {}).get("status", "")) == kind), None)
        if first:
            lines.append(f"  first {kind}: {first.split(':', 1)[1].strip() if ':' in first else first}")
    notes = Counter()
    for p in points:
        n = str(info.get(p.point_id, {}).get("note", "") or "").strip()
        if n and n != "nan" and not n.startswith("reference skipped"):
            notes[n] += 1
    for n, k in notes.most_common():
        lines.append(f"  warning ({k} point{'s' if k > 1 else ''}): {n}")
    lines += _fastest(points, info, samples, label)
    return lines


def _fastest(points, info, samples, label) -> list[str]:
    totals: dict[str, list[float]] = {}
    for pid, _, _, ps, ms in samples:
        if ps == "frame/total":
            totals.setdefault(pid, []).append(ms)
    best: dict[tuple, tuple[float, dict]] = {}
    for p in points:
        t = totals.get(p.point_id)
        if not t or outcome(info.get(p.point_id, {}).get("status", "")) != "ok":
            continue
        w = tuple((k, getattr(p, k)) for k in WORKLOAD_KEYS)
        med = float(np.median(t))
        if w not in best or med < best[w][0]:
            best[w] = (med, p)
    if len(best) <= 1 and not any(len(totals.get(p.point_id, [])) for p in points):
        return []
    out = ["  fastest per workload (median frame/total):"]
    for med, p in list(best.values())[:12]:
        out.append(f"    {med:9.3f} ms  {label(p)}")
    if len(best) > 12:
        out.append(f"    ... {len(best) - 12} more workloads in results.csv")
    return out


def bar_description(text: str, reserve: int = 48) -> str:
    """A progress bar's label cut to what the terminal leaves beside the bar, count and ETA (the
    label gives way first: at 80 columns a bar with a long label collapsed to one character)."""
    width = shutil.get_terminal_size((100, 24)).columns
    room = max(0, width - reserve)
    return text if len(text) <= room else (text[:max(0, room - 1)] + "…" if room > 1 else "")
