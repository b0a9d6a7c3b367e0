"""Which code measured a table's rows. Every point records the code version its rounds ran
(harness.measure.code_version: the shaders it compiled and the modules of its techniques and of
the renderer; "a+b" where its rounds ran two). One configuration runs the same code at every count
and size, so two versions among its rows are two versions of the code: `merge` and `plot` say so
in one line, naming the configurations."""
from __future__ import annotations

import json
import math


def _params(v) -> str:
    if isinstance(v, dict):
        return json.dumps(v, sort_keys=True) if v else ""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return str(v)


def _has(v) -> bool:
    try:
        return float(v) > 0
    except (TypeError, ValueError):
        return False


def configuration(row) -> str:
    """What decides a row's code: the technique, mode and parameters of each kind it has items
    of, the shading path and the motion path (a point's dict or a results row alike)."""
    parts = []
    for kind, tech, mode, params in (("decals", "decal_technique", "blend", "decal_params"),
                                     ("lights", "light_technique", "falloff", "light_params")):
        if _has(row.get(kind)):
            p = _params(row.get(params))
            parts.append(f"{row.get(tech)}/{row.get(mode)}" + (f" {p}" if p else ""))
    if not parts:
        parts.append(f"{row.get('decal_technique')}+{row.get('light_technique')}")
    text = " + ".join(parts) + f" ({row.get('shading') or 'deferred'}"
    motion = row.get("motion")
    if isinstance(motion, str) and motion and motion != "host":
        text += f", motion {motion}"
    return text + ")"


def versions(value) -> set[str]:
    """The code versions of one point's record ("a+b": its rounds ran two; nothing recorded: none)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return set()
    return {v for v in str(value).split("+") if v and v != "nan"}


def mixed(rows) -> dict[str, set[str]]:
    """{configuration: its code versions} for each configuration of `rows` (mappings with the
    configuration's keys and code_version) measured by more than one."""
    by_config: dict[str, set[str]] = {}
    for r in rows:
        vs = versions(r.get("code_version"))
        if vs:
            by_config.setdefault(configuration(r), set()).update(vs)
    return {c: vs for c, vs in sorted(by_config.items()) if len(vs) > 1}


def mixed_line(found: dict[str, set[str]], where: str = "") -> str:
    """One line naming each configuration of `found` and its versions ('' when none)."""
    if not found:
        return ""
    each = (f"{c} measured by {len(vs)} code versions ({', '.join(sorted(vs))})" for c, vs in found.items())
    return "rows from different code: " + "; ".join(each) + (f" ({where})" if where else "")


def mixed_note(found: dict[str, set[str]]) -> str:
    """The same, short enough for a figure's caption: the configurations and how many versions."""
    if not found:
        return ""
    return "rows from different code: " + "; ".join(f"{c} ({len(vs)} code versions)" for c, vs in found.items())
