"""The one way a named value is declared: a Knob says its type, default, allowed values (bounds,
choices, or a rule), help text, command-line flag and the schema version it appeared in. The
run's knobs and the sweep protocol (harness.config) and the techniques' parameters
(techniques.base.Param, a Knob) are all Knobs, so one check, one error message style, one flag
parser and one reference generator serve them all.

This module sits below the techniques (it imports nothing of the project), so a technique's
parameter declaration uses it without reaching the harness.
"""
from __future__ import annotations

import argparse
import math
import numbers
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np


class ConfigError(ValueError):
    """A knob got a value it cannot take; the message names the knob and the value."""


# -- converters: a value in, the typed value out (TypeError names what was expected) --------------
def as_int(v):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise TypeError("expected an integer")
    return int(v)


def as_float(v):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError("expected a number")
    v = float(v)
    if not math.isfinite(v):
        raise TypeError("expected a finite number")
    return v


def as_str(v):
    if not isinstance(v, str):
        raise TypeError("expected a string")
    return v


def as_float_or_none(v):
    if v is None or (isinstance(v, str) and v.lower() == "none"):
        return None
    return as_float(v)


def as_bool(v):
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError("expected true or false")
    return bool(v)


def converter_for(default) -> Callable:
    """The converter of a value of `default`'s type (a technique parameter's type is its default's)."""
    for kind, conv in ((bool, as_bool), (int, as_int), (float, as_float), (str, as_str)):
        if isinstance(default, kind):
            return conv
    raise TypeError(f"no parameter type for a default of {type(default).__name__} ({default!r})")


PYTHON_TYPES = {as_int: int, as_float: float, as_float_or_none: float | None, as_str: str, as_bool: bool}
TYPE_NAMES = {as_int: "integer", as_float: "number", as_float_or_none: "number or none", as_bool: "true/false",
              as_str: "string"}


def _bool_text(s: str) -> bool:
    if s.lower() in ("true", "1", "yes", "on"):
        return True
    if s.lower() in ("false", "0", "no", "off"):
        return False
    raise ValueError(s)


# A command-line value's text to the converter's input; a ValueError says what was expected.
_FROM_TEXT = {as_int: int, as_float: float, as_str: str, as_bool: _bool_text,
              as_float_or_none: lambda s: None if s.lower() == "none" else float(s)}
_TEXT_EXPECTED = {as_int: "an integer", as_float: "a number", as_float_or_none: "a number or none",
                  as_bool: "true or false"}


def number_text(x) -> str:
    """A bound as a reader writes it: 1 for 1.0, 0.5, 1e+12."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


@dataclass(frozen=True)
class Knob:
    name: str                                   # sweep key / results column / parameter key
    convert: Callable[[Any], Any]               # one of the as_* converters: the type
    default: Any
    help: str
    low: float | None = None                    # bounds, inclusive unless *_open
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    rule: Callable[[Any], str | None] | None = None   # what bounds and choices cannot say: value -> why not
    allowed: str | Callable[[], str] | None = None    # the rule in the reference's words
    flag: str | None = None                     # command-line flag (default --name-with-dashes)
    since: int = 1                              # the axis schema version that added it (harness.config)
    frame: str | None = None                    # the FrameConfig field it sets, if any
    scene: bool = False                         # a field of the scene (harness.workload.SceneSpec)

    @property
    def cli_flag(self) -> str:
        return self.flag or "--" + self.name.replace("_", "-")

    @property
    def python_type(self):
        return PYTHON_TYPES.get(self.convert, Any)

    @property
    def type_name(self) -> str:
        return TYPE_NAMES.get(self.convert, getattr(self.convert, "__name__", "value"))

    def bounds_text(self) -> str:
        """'>= 0', '> 0', '>= 1 and <= 4', '> 0 and <= 1', '' without bounds."""
        said = []
        if self.low is not None:
            said.append(f"{'>' if self.low_open else '>='} {number_text(self.low)}")
        if self.high is not None:
            said.append(f"{'<' if self.high_open else '<='} {number_text(self.high)}")
        return " and ".join(said)

    def allowed_text(self) -> str:
        """What the knob takes, in words (the spec reference and `decalbench techniques`)."""
        parts = []
        if self.choices is not None:
            parts.append("one of " + ", ".join(map(str, self.choices)))
        if self.bounds_text():
            parts.append(self.bounds_text())
        if self.allowed is not None:
            parts.append(self.allowed() if callable(self.allowed) else self.allowed)
        return "; ".join(parts)

    def coerce(self, v):
        """(the typed value, None), or (v, what is wrong with it)."""
        try:
            v = self.convert(v)
        except TypeError as exc:
            if self.choices is not None:
                return v, "must be one of " + ", ".join(map(str, self.choices))
            b = self.bounds_text()
            return v, f"{exc}{' ' + b if b else ''}"
        if v is None:
            return v, None
        if self.choices is not None and v not in self.choices:
            return v, "must be one of " + ", ".join(map(str, self.choices))
        lo, hi = self.low, self.high
        if (lo is not None and (v <= lo if self.low_open else v < lo)) or \
                (hi is not None and (v >= hi if self.high_open else v > hi)):
            return v, f"must be {self.bounds_text()}"
        if self.rule is not None:
            msg = self.rule(v)
            if msg:
                return v, msg
        return v, None

    def problem(self, v) -> str | None:
        """What is wrong with `v`, or None."""
        return self.coerce(v)[1]

    def validate(self, v, label: str | None = None, error: type[Exception] = ConfigError):
        """The typed, checked value; else `error` naming the knob (or `label`) and the value."""
        label = label or f"{self.name} ="
        typed, msg = self.coerce(v)
        if msg:
            raise error(f"{label} {v!r}: {msg}")
        return typed

    def from_text(self, text: str, label: str | None = None):
        """A command-line value: parsed by the knob's type, then validated."""
        label = label or self.cli_flag
        try:
            v = _FROM_TEXT[self.convert](text)
        except ValueError:
            raise ConfigError(f"{label} {text!r}: expected {_TEXT_EXPECTED.get(self.convert, 'a value')}"
                              + (f" {self.bounds_text()}" if self.bounds_text() else "")) from None
        return self.validate(v, label)


class Checked(argparse.Action):
    """A flag parsed and checked by its Knob as it is parsed; a bad value raises ConfigError,
    which the command line prints as one line."""

    def __init__(self, *args, knob: Knob, **kw):
        self.knob = knob
        super().__init__(*args, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, self.knob.from_text(values, option_string))


def add_flag(p: argparse.ArgumentParser, knob: Knob, default=..., help: str | None = None, dest: str | None = None):
    """The knob's command-line flag (its default unless `default` is given)."""
    default = knob.default if default is ... else default
    shown = "none" if default is None else default
    p.add_argument(knob.cli_flag, dest=dest or knob.name, action=Checked, knob=knob, default=default,
                   help=help if help is not None else f"{knob.help} (default {shown})")
