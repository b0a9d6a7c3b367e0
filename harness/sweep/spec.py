"""Sweep specs: the TOML format (see the package docstring), its validation with errors that
name the file, key and value, and the points of the cartesian product."""
from __future__ import annotations

import itertools
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from harness.config import KNOB, PROTOCOL
from harness.point import Point, current_point_class, point_id  # noqa: F401 (point_id: the sweep's name for it)
from harness.schema import ConfigError

SPECS_DIR = Path(__file__).resolve().parent.parent / "specs"


class SweepError(ValueError):
    """A sweep spec or output folder is wrong; the message names the file, key and value."""


# The axes: the declared knobs (harness/config.py), one registry; PROTOCOL's keys likewise.
AXES = KNOB
TOP_KEYS = {"name", "description", "protocol", "fixed", "axes", "decal_params", "light_params", "decal_axes",
            "light_axes"}
ERROR_COLUMNS = ("rmse", "max_abs", "psnr", "bad_pixels", "rmse_vs_exact", "max_abs_vs_exact", "psnr_vs_exact")
STAT_COLUMNS = ("median", "p5", "p95", "mean", "std", "count", "rounds")


@dataclass
class Spec:
    source: str
    name: str
    protocol: dict
    fixed: dict
    axes: dict                 # key -> list of values (spec order)
    decal_params: dict = field(default_factory=dict)   # technique -> {param: value or list of values}
    light_params: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)
    decal_axes: dict = field(default_factory=dict)     # technique -> {axis key: list of values}
    light_axes: dict = field(default_factory=dict)

    def points(self) -> list[Point]:
        """Every point of the cartesian product, each a checked, immutable Point."""
        keys = list(self.axes)
        out = []
        for combo in itertools.product(*(self.axes[k] for k in keys)):
            p = {k: knob.default for k, knob in AXES.items()}
            p.update(self.fixed)
            p.update(zip(keys, combo))
            out.extend(self._technique_points(p))
        seen = set()
        unique = []
        for p in out:  # an axis repeated a value: keep one
            if p.point_id not in seen:
                seen.add(p.point_id)
                unique.append(p)
        return unique

    def _technique_points(self, p: dict) -> list[Point]:
        """One point per combination of the point's techniques' own axes: list-valued technique
        parameters and [decal_axes.TECH] / [light_axes.TECH] keys."""
        dt, lt = p["decal_technique"], p["light_technique"]
        dp, lp = self.decal_params.get(dt, {}), self.light_params.get(lt, {})
        extra = [(("decal_params", k), v) for k, v in dp.items() if isinstance(v, list)]
        extra += [(("light_params", k), v) for k, v in lp.items() if isinstance(v, list)]
        extra += [((None, k), v) for k, v in {**self.decal_axes.get(dt, {}), **self.light_axes.get(lt, {})}.items()]
        out = []
        for combo in itertools.product(*(v for _, v in extra)):
            q = dict(p)
            q["decal_params"] = {k: v for k, v in dp.items() if not isinstance(v, list)}
            q["light_params"] = {k: v for k, v in lp.items() if not isinstance(v, list)}
            for ((where, k), _), v in zip(extra, combo):
                if where is None:
                    q[k] = v
                else:
                    q[where][k] = v
            out.append(current_point_class().of(q))
        return out

    def to_dict(self) -> dict:
        d = {"name": self.name, "source": self.source, "protocol": self.protocol, "fixed": self.fixed,
             "axes": self.axes, "decal_params": self.decal_params, "light_params": self.light_params}
        for k in ("decal_axes", "light_axes"):  # only when used: run.json of older specs stays the same
            if getattr(self, k):
                d[k] = getattr(self, k)
        return d


def _check_value(src: str, where: str, key: str, v, table: dict):
    try:
        return table[key].validate(v, f"{src}: {where} {key} =")
    except ConfigError as exc:
        raise SweepError(str(exc)) from None


def _check_technique_table(source, sect: str, kind: str, tech: str, table) -> None:
    """A [decal_params.TECH] / [decal_axes.TECH] (or light_) table names a registered technique."""
    import techniques
    if tech not in techniques.names(kind):
        raise SweepError(f"{source}: [{sect}.{tech}]: unknown {kind} technique; "
                         f"registered: {', '.join(techniques.names(kind))}")
    if not isinstance(table, dict):
        raise SweepError(f"{source}: [{sect}.{tech}] must be a table, got {table!r}")


def parse_spec(data: dict, source: str = "<spec>") -> Spec:
    """Validate a spec dict (as loaded from TOML); errors name the source, key and value."""
    if not isinstance(data, dict):
        raise SweepError(f"{source}: a sweep spec must be a table")
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise SweepError(f"{source}: unknown top-level key(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(TOP_KEYS))}")
    for sect in ("protocol", "fixed", "axes", "decal_params", "light_params", "decal_axes", "light_axes"):
        if sect in data and not isinstance(data[sect], dict):
            raise SweepError(f"{source}: [{sect}] must be a table, got {data[sect]!r}")
    protocol = {}
    for k, v in data.get("protocol", {}).items():
        if k not in PROTOCOL:
            raise SweepError(f"{source}: [protocol] unknown key {k!r} (= {v!r}); known: {', '.join(PROTOCOL)}")
        protocol[k] = _check_value(source, "[protocol]", k, v, PROTOCOL)
    protocol = {**{k: knob.default for k, knob in PROTOCOL.items()}, **protocol}
    fixed = {}
    for k, v in data.get("fixed", {}).items():
        if k not in AXES:
            raise SweepError(f"{source}: [fixed] unknown key {k!r} (= {v!r}); known: {', '.join(AXES)}")
        if isinstance(v, list):
            raise SweepError(f"{source}: [fixed] {k} = {v!r}: one value expected (put lists under [axes])")
        fixed[k] = _check_value(source, "[fixed]", k, v, AXES)
    axes = {}
    for k, vals in data.get("axes", {}).items():
        if k not in AXES:
            raise SweepError(f"{source}: [axes] unknown key {k!r} (= {vals!r}); known: {', '.join(AXES)}")
        if k in fixed:
            raise SweepError(f"{source}: {k!r} is both in [fixed] and in [axes]")
        if not isinstance(vals, list):
            raise SweepError(f"{source}: [axes] {k} = {vals!r}: expected a list of values")
        if not vals:
            raise SweepError(f"{source}: [axes] {k} = []: an axis needs at least one value")
        axes[k] = [_check_value(source, "[axes]", k, v, AXES) for v in vals]
    params = {}
    for sect, kind in (("decal_params", "decals"), ("light_params", "lights")):
        params[sect] = {}
        for tech, table in data.get(sect, {}).items():
            import techniques
            _check_technique_table(source, sect, kind, tech, table)
            known = techniques.get(kind, tech).params
            bad = set(table) - set(known)
            if bad:
                raise SweepError(f"{source}: [{sect}.{tech}] unknown parameter(s) {', '.join(sorted(bad))}; "
                                 f"known: {', '.join(sorted(known)) or 'none'}")
            from techniques.base import TechniqueError
            for k, v in table.items():
                if isinstance(v, list) and not v:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k} = []: a parameter axis needs at least one value")
                for one in (v if isinstance(v, list) else [v]):
                    try:
                        techniques.get(kind, tech).checked_params({k: one})
                    except TechniqueError as exc:
                        raise SweepError(f"{source}: [{sect}.{tech}] {exc}") from None
            params[sect][tech] = dict(table)
    tech_axes = {}
    for sect, kind in (("decal_axes", "decals"), ("light_axes", "lights")):
        tech_axes[sect] = {}
        for tech, table in data.get(sect, {}).items():
            _check_technique_table(source, sect, kind, tech, table)
            tech_axes[sect][tech] = {}
            for k, vals in table.items():
                if k not in AXES or k in ("decal_technique", "light_technique"):
                    raise SweepError(f"{source}: [{sect}.{tech}] unknown key {k!r} (= {vals!r}); known: "
                                     f"{', '.join(a for a in AXES if a not in ('decal_technique', 'light_technique'))}")
                if k in axes or k in fixed:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k}: already in [{'axes' if k in axes else 'fixed'}]; "
                                     "a technique axis must be a key the main sweep leaves at its default")
                if not isinstance(vals, list) or not vals:
                    raise SweepError(f"{source}: [{sect}.{tech}] {k} = {vals!r}: expected a non-empty list of values")
                tech_axes[sect][tech][k] = [_check_value(source, f"[{sect}.{tech}]", k, v, AXES) for v in vals]
    if not axes and not fixed:  # a run of one default point is never what such a file meant
        raise SweepError(f"{source}: no [axes] and no [fixed]: nothing to sweep; add e.g. "
                         "[axes] decals = [10, 100] (a single point: its values under [fixed])")
    name = data.get("name", Path(source).stem if source != "<spec>" else "sweep")
    if not isinstance(name, str):
        raise SweepError(f"{source}: name = {name!r}: expected a string")
    return Spec(source, name, protocol, fixed, axes, params["decal_params"], params["light_params"], raw=data,
                decal_axes=tech_axes["decal_axes"], light_axes=tech_axes["light_axes"])


def resolve_spec_path(path: str | os.PathLike) -> Path:
    """A path, or the name of a spec shipped in harness/specs (e.g. `paper-quick`)."""
    p = Path(path)
    if p.exists():
        return p
    for cand in (SPECS_DIR / p.name, SPECS_DIR / f"{p.name}.toml"):
        if cand.exists():
            return cand
    shipped = ", ".join(sorted(q.stem for q in SPECS_DIR.glob("*.toml")))
    raise SweepError(f"{path}: no such spec file (shipped specs: {shipped})")


def load_spec(path: str | os.PathLike) -> Spec:
    """A spec file; `FILE#SECTION` picks one sweep of a file that holds several (e.g. paper.toml#decals)."""
    text = str(path)
    section = None
    if "#" in text and not Path(text).exists():
        text, section = text.rsplit("#", 1)
    p = resolve_spec_path(text)
    if p.is_dir():
        raise SweepError(f"{p}: is a directory, not a sweep spec; name a .toml file in it "
                         f"(or one of harness/specs, e.g. paper-quick)")
    try:
        data = tomllib.loads(p.read_text())
    except OSError as exc:
        raise SweepError(f"{p}: cannot read the spec: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise SweepError(f"{p}: not a text file (not UTF-8): a sweep spec is TOML") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{p}: not valid TOML: {exc}") from None
    sections = [k for k, v in data.items() if isinstance(v, dict) and "axes" in v]
    # The source as the user would name it: a spec shipped with the suite by its repository path,
    # so run.json holds no machine's path.
    shipped = SPECS_DIR in p.resolve().parents
    src = f"harness/specs/{p.name}" if shipped else str(p)
    if section is not None:
        if section not in sections:
            raise SweepError(f"{p}: no sweep section {section!r}; sections: {', '.join(sections) or 'none'}")
        return parse_spec(data[section], f"{src}#{section}")
    if sections and not ({"axes", "fixed", "protocol"} & set(data)):
        raise SweepError(f"{p} holds several sweeps ({', '.join(sections)}): name one as "
                         f"{p.stem}#{sections[0]} (or run `decalbench paper` for the paper specs)")
    return parse_spec(data, src)


