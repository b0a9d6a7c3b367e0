"""The reference of the sweep spec keys, generated from the one schema: the protocol keys
(harness.sweep.spec PROTOCOL), the axis keys (harness.config KNOBS, which the command-line flags
come from too) and every registered technique's parameters (techniques.base.Param).

    python -m harness.spec_reference > docs/specs.md

The committed docs/specs.md is this module's output (a test compares them), so a key added to
the schema without being documented here fails the test rather than going unmentioned.
"""
from __future__ import annotations

import math
import sys

# What each top-level key of a spec holds. The keys themselves come from the spec parser
# (TOP_KEYS); a key that it accepts and this table does not describe fails the generator.
TOP_KEY_HELP = {
    "name": "the sweep's name (default: the file's stem); written into run.json",
    "description": "free text, kept in run.json",
    "protocol": "how each point is measured: the keys of [protocol] below",
    "fixed": "axis keys with one value each: the same for every point",
    "axes": "axis keys with a list of values each: the points are their cartesian product",
    "decal_params": "[decal_params.TECH]: parameters of one decal technique; a list of values is an axis "
                    "swept only with that technique",
    "light_params": "[light_params.TECH]: the same for a light technique",
    "decal_axes": "[decal_axes.TECH]: extra axis keys (lists) swept only with that decal technique; a key "
                  "the main sweep leaves at its default",
    "light_axes": "[light_axes.TECH]: the same for a light technique",
}

# What each protocol key does; its type, default and allowed values come from PROTOCOL.
PROTOCOL_HELP = {
    "warmup": "frames rendered before each measured batch (the minimum when warmup_tol > 0)",
    "frames": "measured frames per point and round",
    "rounds": "every point once per round, rounds interleaved so drift hits all points alike",
    "error": "image error against the brute-force reference (one untimed render per point)",
    "counters": "work counters (candidates, true overlaps, ...) from one untimed render per point",
    "max_reference_work": "pixels x items above which the reference render is skipped (the row says so)",
    "max_work": "brute-force points above this many pixels x items are skipped (a status row); none: no limit",
    "warmup_tol": "warm up until 4 frames agree within this fraction (0: the fixed count `warmup`)",
    "warmup_ms": "... and at least this much GPU time has passed",
    "warmup_max_s": "... giving up after this many seconds (recorded as warmup_unconverged)",
    "max_point_s": "GPU seconds the measured frames of one point and round may take; fewer frames (>= 3) "
                   "past it; none: no limit",
    "calibrate": "device calibration (harness/calibrate.py) at the sweep's first resolution, into run.json",
}

_PROBES = {"int": (-10**12, -1, 0, 10**12), "float": (-1e30, -1.0, 0.0, 1.0, 1e30),
           "str": ("\0", "")}


def _type_name(convert) -> str:
    from harness.config import as_bool, as_float, as_float_or_none, as_int, as_str
    return {as_int: "integer", as_float: "number", as_float_or_none: "number or none", as_bool: "true/false",
            as_str: "string"}.get(convert, convert.__name__)


def _allowed(convert, check) -> str:
    """What a check refuses, in its own words: its messages for a few values outside any range."""
    from harness.config import as_float, as_float_or_none, as_int, as_str
    if check is None:
        return ""
    probes = (_PROBES["int"] if convert is as_int else _PROBES["float"] if convert in (as_float, as_float_or_none)
              else _PROBES["str"] if convert is as_str else ())
    said = []
    for v in probes:
        try:
            msg = check(v)
        except Exception:  # a probe of a type the check does not take: it says nothing
            msg = None
        if msg and msg.startswith("unknown") and "; " in msg:  # a name check: what it lists is what it takes
            msg = msg.split("; ", 1)[1]
        if msg and msg not in said:
            said.append(msg)
    return "; ".join(said)


def _value(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isfinite(v) and (abs(v) >= 1e6):
        return f"{v:g}"
    return repr(v) if isinstance(v, str) else str(v)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return out + ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]


def reference() -> str:
    import techniques
    from harness.config import KNOBS
    from harness.sweep.spec import PROTOCOL, TOP_KEYS
    missing = [k for k in sorted(TOP_KEYS) if k not in TOP_KEY_HELP] + [k for k in PROTOCOL if k not in PROTOCOL_HELP]
    stale = [k for k in TOP_KEY_HELP if k not in TOP_KEYS] + [k for k in PROTOCOL_HELP if k not in PROTOCOL]
    if missing or stale:
        raise KeyError(f"harness/spec_reference.py: describe {', '.join(missing) or '-'}; "
                       f"no longer in the schema: {', '.join(stale) or '-'}")
    lines = ["# Sweep spec reference", "",
             "<!-- Generated by `python -m harness.spec_reference > docs/specs.md`; do not edit by hand. -->", "",
             "A sweep spec is a TOML file (`decalbench sweep FILE --out DIR`); the shipped ones are in "
             "`harness/specs/`. Every key below is checked before the first measurement: an unknown key or a "
             "value outside what is allowed is an error naming the file, the key and the value.", "",
             "## Top-level keys", ""]
    lines += _table(["key", "holds"], [[f"`{k}`", TOP_KEY_HELP[k]] for k in TOP_KEY_HELP if k in TOP_KEYS])
    lines += ["", "## [protocol]", "", "All optional.", ""]
    lines += _table(["key", "type", "default", "allowed", "meaning"],
                    [[f"`{k}`", _type_name(conv), f"`{_value(default)}`", _allowed(conv, check), PROTOCOL_HELP[k]]
                     for k, (conv, default, check) in PROTOCOL.items()])
    lines += ["", "## Axis keys: [fixed], [axes], [decal_axes.TECH], [light_axes.TECH]", "",
              "One value under `[fixed]`, a list under `[axes]`. The same knobs are the command-line flags of "
              "`render` and `compare` (the flag column).", ""]
    lines += _table(["key", "flag", "type", "default", "allowed", "meaning"],
                    [[f"`{k.name}`", f"`{k.cli_flag}`", _type_name(k.convert), f"`{_value(k.default)}`",
                      _allowed(k.convert, k.check), k.help] for k in KNOBS])
    lines += ["", "## Technique parameters: [decal_params.TECH], [light_params.TECH]", "",
              "A value, or a list of values (an axis swept only with that technique). On the command line: "
              "`--param KIND.TECH.KEY=VALUE`.", ""]
    rows = []
    for cls in techniques.all_techniques():
        sect = "decal_params" if cls.kind == "decals" else "light_params"
        for key, prm in cls.params.items():
            allowed = ("one of " + ", ".join(map(_value, prm.choices))) if prm.choices else prm._range().strip()
            rows.append([f"`[{sect}.{cls.name}]`", f"`{key}`", type(prm.default).__name__,
                         f"`{_value(prm.default)}`", allowed, prm.help])
    lines += _table(["table", "key", "type", "default", "allowed", "meaning"], rows)
    return "\n".join(lines) + "\n"


def main() -> int:
    sys.stdout.write(reference())
    return 0


if __name__ == "__main__":
    sys.exit(main())
