"""The regression gate's matrices: spec files (harness/specs/regress-full.toml, regress-quick.toml)
read by the sweep's spec parser like any other spec, and the matrix dict derived from them.

The dict is what the candidate sends to both workers, the baseline's too, and the baseline is an
older commit whose worker reads this dict and no spec (harness/regress_worker.py builds the points
from it). So the dict's keys and meaning are part of the A/B protocol and stay as they were:

  resolution, decal_size, blend, falloff   one value each (every section must agree)
  decal_counts, light_counts               the [decals] / [lights] sections' count axes
  decal_techniques, light_techniques       their technique axis; None: every registered one
  rotations                                the [decals] tilt (0.0: on the surface)
  as_rotations                             the tilts of the decal techniques that build
                                           acceleration structures ([decals.decal_axes.TECH])
  moving                                   the [moving] section: decals, moving, spawn_per_frame,
                                           techniques and the `update` values they all take
  rounds, frames, warmup                   the first section's [protocol]

A section a file leaves out is a kind the gate does not measure. Anything a spec can say that
this dict cannot carry is refused by name, so the file never means more than the gate measures.
"""
from __future__ import annotations

from harness.config import KNOB
from harness.sweep.spec import SPECS_DIR, Spec, SweepError, load_spec

MATRIX_NAMES = ("full", "quick")
SECTIONS = ("decals", "lights", "moving")
# The keys that the wire holds one value of, for every section.
SHARED = ("resolution", "decal_size", "blend", "falloff")


def matrix_file(name: str):
    return SPECS_DIR / f"regress-{name}.toml"


def _sections(name: str) -> dict[str, Spec]:
    import tomllib
    path = matrix_file(name)
    data = tomllib.loads(path.read_text())
    unknown = set(data) - set(SECTIONS)
    if unknown:
        raise SweepError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}; the gate's are "
                         f"{', '.join(SECTIONS)}")
    return {s: load_spec(f"{path}#{s}") for s in SECTIONS if s in data}


def _one(spec: Spec, key: str):
    """A key the wire holds one value of: the section's [fixed] value, else the declared default."""
    if key in spec.axes:
        raise SweepError(f"{spec.source}: [axes] {key}: the gate's matrix holds one {key}; put it under [fixed]")
    return spec.fixed.get(key, KNOB[key].default)


def _axis(spec: Spec, key: str, default):
    """An axis of the section (a [fixed] value is a one-value axis), else `default`."""
    if key in spec.axes:
        return list(spec.axes[key])
    return [spec.fixed[key]] if key in spec.fixed else default


def _only(spec: Spec, allowed: set[str]) -> None:
    """The section sets nothing the wire cannot carry."""
    extra = (set(spec.fixed) | set(spec.axes)) - allowed - set(SHARED)
    if extra:
        raise SweepError(f"{spec.source}: {', '.join(sorted(extra))}: not part of the gate's matrix "
                         f"(a section of it sets {', '.join(sorted(allowed | set(SHARED)))})")


def _common(spec: Spec, tables: dict, key: str, what: str) -> list:
    """The one list every technique table of the section gives `key` (the wire holds one)."""
    lists = {tech: t.get(key) for tech, t in tables.items()}
    values = {tuple(v) if isinstance(v, list) else (v,) for v in lists.values()}
    if len(values) != 1 or (None,) in values:
        raise SweepError(f"{spec.source}: {what}: every technique table must give the same {key} list "
                         f"(the gate's matrix holds one); got {lists}")
    return list(values.pop())


def _decals(spec: Spec) -> dict:
    import techniques
    _only(spec, {"decals", "decal_technique", "light_technique", "rotation_deg"})
    if spec.decal_params or spec.light_params or spec.light_axes:
        raise SweepError(f"{spec.source}: technique parameters are the gate's --param, not its matrix's")
    for tech, table in spec.decal_axes.items():
        if "acceleration_structure" not in techniques.get("decals", tech).requires or set(table) != {"rotation_deg"}:
            raise SweepError(f"{spec.source}: [decal_axes.{tech}]: the gate's matrix tilts only the decal "
                             "techniques that build acceleration structures (rotation_deg)")
    rotations = [_one(spec, "rotation_deg") or 0.0]  # the worker sends 0.0 as none: on the surface
    tilted = _common(spec, spec.decal_axes, "rotation_deg", "[decal_axes]") if spec.decal_axes else rotations
    return {"decal_counts": _axis(spec, "decals", []), "decal_techniques": _axis(spec, "decal_technique", None),
            "rotations": rotations, "as_rotations": tilted}


def _lights(spec: Spec) -> dict:
    _only(spec, {"lights", "light_technique", "decal_technique"})
    if spec.decal_params or spec.light_params or spec.decal_axes or spec.light_axes:
        raise SweepError(f"{spec.source}: technique parameters and axes are the gate's --param, not its matrix's")
    return {"light_counts": _axis(spec, "lights", []), "light_techniques": _axis(spec, "light_technique", None)}


def _moving(spec: Spec) -> dict:
    _only(spec, {"decals", "moving", "spawn_per_frame", "decal_technique", "light_technique"})
    names = _axis(spec, "decal_technique", None)
    if not names or set(spec.decal_params) != set(names) or spec.light_params or spec.decal_axes:
        raise SweepError(f"{spec.source}: a moving section names its decal techniques and gives each the same "
                         "[decal_params.TECH] update list")
    return {"moving": {"decals": _one(spec, "decals"), "moving": _one(spec, "moving"),
                       "spawn_per_frame": _one(spec, "spawn_per_frame"), "techniques": names,
                       "updates": _common(spec, spec.decal_params, "update", "[decal_params]")}}


def matrix(name: str) -> dict:
    """The matrix dict of the gate's matrix `name` (full, quick): the wire format above."""
    if name not in MATRIX_NAMES:
        raise SweepError(f"no regression matrix {name!r}; the gate's are {', '.join(MATRIX_NAMES)}")
    specs = _sections(name)
    if not specs:
        raise SweepError(f"{matrix_file(name)}: no [decals], [lights] or [moving] section: nothing to measure")
    first = next(iter(specs.values()))
    for spec in specs.values():
        if spec is not first and "protocol" in spec.raw:
            raise SweepError(f"{spec.source}: [protocol]: the gate's protocol is the first section's "
                             f"({first.source}); leave it out here")
    shared = {}
    for key in SHARED:
        values = {s.source: _one(s, key) for s in specs.values() if key in s.fixed or s is first}
        if len(set(values.values())) != 1:
            raise SweepError(f"{matrix_file(name)}: {key}: the gate's matrix holds one value; the sections "
                             f"give {values}")
        shared[key] = next(iter(values.values()))
    m = {**shared, "decal_counts": [], "light_counts": [], "rotations": [0.0], "as_rotations": [0.0],
         "decal_techniques": [], "light_techniques": []}
    for section, derive in (("decals", _decals), ("lights", _lights), ("moving", _moving)):
        if section in specs:
            m.update(derive(specs[section]))
    m.update({k: first.protocol[k] for k in ("rounds", "frames", "warmup")})
    return m
