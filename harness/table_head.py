"""What the head of every written table says about its numbers, besides the protocol: how much of
the sweep they are (points measured of those that can run, rounds per point), how many hosts
measured their rounds, and what the device is where a reader could take it for something else.
`decalbench paper`, `ikkala`, `dynamic-report` and `gpu-fold` all put these lines at their head.

A round's host is recorded in a folder's hosts.jsonl (a line per (point, round), the last one
counts): `gpu-fold` writes it for every round it brings in, from the run that measured it. Rounds
without a line there take their folder's host where run.json names only one (a folder measured on
one machine), the point's own host in a merged folder, else are counted as of an unrecorded host."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from harness.files import read_jsonl

# The GPUs of results/gpu expose VK_KHR_ray_tracing_pipeline without VK_KHR_ray_query and have no
# RT cores: a table of theirs is read as RT-core numbers unless it says otherwise.
NO_RT_CORE_GPUS = ("NVIDIA H100", "NVIDIA H200")
NO_RT_CORES = ("The NVIDIA H100 and H200 have no RT cores: their drivers traverse acceleration structures "
               "on the shader cores. They expose ray-tracing pipelines but not ray queries, so the "
               "acceleration-structure method runs as the ray-tracing-pipeline technique; its rows are not "
               "RT-core hardware numbers.")
HOSTS = "hosts.jsonl"
UNRECORDED = ""
# Statuses of points that never run on the device (harness.sweep.points.why_not): not "missing".
CANNOT_RUN = ("unsupported", "skipped")


def device_notes(device: str) -> list[str]:
    """What a table of `device` must say about the device itself."""
    return [NO_RT_CORES] if any(g.lower() in str(device).lower() for g in NO_RT_CORE_GPUS) else []


def cannot_run(status) -> bool:
    return str(status or "").startswith(CANNOT_RUN)


@dataclass
class Completeness:
    """statuses: {point_id: status} of every point of the sweep; rounds: {point_id: committed
    rounds}; planned: the protocol's rounds; hosts: {(point_id, round): host}."""
    statuses: dict
    rounds: dict
    planned: int
    hosts: dict = field(default_factory=dict)

    @property
    def runnable(self) -> list[str]:
        return [p for p, s in self.statuses.items() if not cannot_run(s) or self.rounds.get(p)]

    @property
    def measured(self) -> list[str]:
        return [p for p in self.runnable if self.rounds.get(p, 0) > 0]

    @property
    def per_point(self) -> tuple[int, int]:
        per = [self.rounds[p] for p in self.measured]
        return (min(per), max(per)) if per else (0, 0)

    @property
    def partial(self) -> bool:
        return len(self.measured) < len(self.runnable) or self.per_point[0] < self.planned

    def line(self) -> str:
        """"partial: N of M points measured, rounds per point min–max of R" (or "complete: ...")."""
        lo, hi = self.per_point
        text = (f"{'partial' if self.partial else 'complete'}: {len(self.measured)} of {len(self.runnable)} "
                f"points measured")
        if self.measured:
            text += f", rounds per point {lo}–{hi} of {self.planned}"
        cannot = len(self.statuses) - len(self.runnable)
        return text + (f"; {cannot} more cannot run on this device" if cannot else "")

    def host_line(self) -> str:
        """How many hosts the rounds came from; the bootstrap draws rounds, so several hosts are named
        as such rather than passed off as one machine's spread."""
        measured = set(self.measured)
        count = Counter(h for (p, _), h in self.hosts.items() if p in measured)
        # rounds of a table read without its folder (or beyond what it records) have no host
        missing = sum(self.rounds[p] for p in measured) - sum(count.values())
        if missing > 0:
            count[UNRECORDED] += missing
        if not count:
            return "no rounds yet"
        known = {h: n for h, n in count.items() if h != UNRECORDED}
        if not known:
            return f"host not recorded for the {count[UNRECORDED]} round(s)"
        text = f"rounds from {len(known)} host{'s' * (len(known) != 1)}"
        named = [f"{h}: {n} round{'s' * (n != 1)}" for h, n in sorted(known.items())]
        text += " (" + ", ".join(named[:4]) + (", …" if len(named) > 4 else "") + ")"
        if count.get(UNRECORDED):
            text += f"; host not recorded for {count[UNRECORDED]} round(s)"
        if len(known) > 1:
            text += "; the verdicts' bootstrap resamples rounds, not hosts as blocks"
        return text


def round_hosts(folder: Path, done, run: dict, info: dict) -> dict:
    """{(point_id, round): host} for the committed (point, round)s `done` of a folder."""
    folder = Path(folder)
    rec = {(str(r["point_id"]), int(r["round"])): str(r.get("host") or UNRECORDED)
           for r in read_jsonl(folder / HOSTS) if isinstance(r.get("round"), int)}
    names = {r.get("host") for r in run.get("runs", []) if isinstance(r, dict) and r.get("host")}
    if not run.get("runs") and run.get("host"):
        names = {run["host"]}
    one = next(iter(names)) if len(names) == 1 and not run.get("merged") else UNRECORDED
    out = {}
    for pid, r in done:
        host = rec.get((pid, r))
        if host is None:
            host = str(info.get(pid, {}).get("host") or UNRECORDED) if run.get("merged") else one
        out[(pid, r)] = host
    return out


def folder_completeness(folder: Path) -> Completeness | None:
    """The completeness of a sweep folder as it is on disk (read only); None for a folder without
    a run.json (a results table alone)."""
    from harness.sweep.merge import read_part
    from harness.sweep.state import State
    folder = Path(folder)
    if not (folder / "run.json").exists():
        return None
    part = read_part(folder, folder)
    state = State(folder, writable=False)
    statuses = {p.point_id: state.info.get(p.point_id, {}).get("status", "pending")
                for p in part.points if p.point_id in part.covered}
    rounds = Counter(pid for pid, _ in state.done if pid in statuses)
    hosts = round_hosts(folder, state.done, part.run, state.info)
    return Completeness(statuses, dict(rounds), int(part.spec.protocol["rounds"]), hosts)


def table_completeness(table, rounds: dict, planned: int, folder: Path | None = None) -> Completeness:
    """The same from a results table and its {point_id: {round: times}} (harness.claims.frame_rounds),
    with the hosts of `folder` where it is a sweep folder."""
    statuses = dict(zip(table["point_id"].astype(str), table["status"].astype(str)))
    hosts = {}
    if folder is not None and (Path(folder) / "run.json").exists():
        from harness.sweep.run_json import read_run_json
        from harness.sweep.state import State
        state = State(Path(folder), writable=False)
        hosts = round_hosts(folder, state.done, read_run_json(Path(folder) / "run.json"), state.info)
    return Completeness(statuses, {p: len(v) for p, v in rounds.items() if p in statuses}, int(planned or 0),
                        hosts)


def head_lines(device: str, done: Completeness | None = None, label: str = "") -> list[str]:
    """The lines a table's head carries: completeness and hosts (where known), then the device's notes."""
    out = []
    if done is not None:
        out.append(f"{label + ': ' if label else ''}{done.line()}; {done.host_line()}.")
    return out + device_notes(device)
