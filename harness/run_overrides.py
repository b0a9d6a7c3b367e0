"""The flags by which a reproduction (`paper`, `ikkala`) runs its shipped specs on the terms of the
machine at hand: --device, --resolution, --frames, --rounds. Declared once here, so the two
commands take the same flags with the same checks; the values they override are the specs' own,
read from the spec files for the help text rather than written again here."""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path


def spec_settings(path: Path) -> dict[str, str]:
    """{resolution, frames, rounds} of a spec file whose sections are sweeps, each the distinct
    values across its sections (e.g. {"resolution": "1920x1017", "frames": "20", "rounds": "3"})."""
    data = tomllib.loads(Path(path).read_text())
    sections = [s for s in data.values() if isinstance(s, dict) and "fixed" in s]

    def values(where: str, key: str) -> str:
        found = sorted({str(s.get(where, {})[key]) for s in sections if key in s.get(where, {})})
        return "/".join(found) or "the default"
    return {"resolution": values("fixed", "resolution"), "frames": values("protocol", "frames"),
            "rounds": values("protocol", "rounds")}


def describe(path: Path) -> str:
    """A spec file in a few words: `ikkala-gpu.toml: 1920x1080, 100 frames x 3 rounds`."""
    s = spec_settings(path)
    return (f"{Path(path).name}: {s['resolution']}, {s['frames']} frames x {s['rounds']} "
            f"round{'' if s['rounds'] == '1' else 's'}")


def add_run_overrides(p: argparse.ArgumentParser, full: Path, quick: Path) -> None:
    """--resolution, --frames, --rounds and --device on `p`: the declared knobs (their one check
    and message), default None so the spec's value holds, the defaults named from the spec files
    run without and with --quick."""
    from harness import config
    from harness.schema import add_flag
    f, q = spec_settings(full), spec_settings(quick)
    for name, what in (("resolution", "the resolution"), ("frames", "the measured frames per point and round"),
                       ("rounds", "the number of interleaved rounds")):
        add_flag(p, config.declared(name), default=None,
                 help=f"override {what} (default {f[name]}; --quick {q[name]})")
    config.add_arguments(p, ("device",))


def apply_overrides(section: dict, resolution: str | None = None, frames: int | None = None,
                    rounds: int | None = None) -> dict:
    """A spec section (a dict as TOML gives it) with the overrides that were given, in place: the
    same points, another resolution or fewer samples (a lent machine's time budget)."""
    if resolution:
        section.setdefault("fixed", {})["resolution"] = resolution
    if frames is not None:  # 0 reaches the spec's check and its error
        section.setdefault("protocol", {})["frames"] = frames
    if rounds is not None:
        section.setdefault("protocol", {})["rounds"] = rounds
    return section
