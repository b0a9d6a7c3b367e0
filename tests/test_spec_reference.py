"""docs/specs.md is the generator's output over the one schema, so it cannot fall behind it."""
from pathlib import Path

import pytest

from harness import spec_reference

DOC = Path(__file__).resolve().parents[1] / "docs" / "specs.md"


def test_committed_reference_is_the_generated_one():
    assert DOC.read_text() == spec_reference.reference(), \
        "docs/specs.md is stale: run `python -m harness.spec_reference > docs/specs.md`"


def test_every_schema_key_and_technique_parameter_is_listed():
    import techniques
    from harness.config import KNOB, PROTOCOL
    from harness.sweep.spec import TOP_KEYS
    text = spec_reference.reference()
    for key in [*TOP_KEYS, *PROTOCOL, *KNOB]:
        assert f"| `{key}` |" in text, key
    params = [(c, k) for c in techniques.all_techniques() for k in c.params]
    assert params, "no technique declares a parameter: the table would be empty"
    for cls, key in params:
        sect = "decal_params" if cls.kind == "decals" else "light_params"
        assert f"| `[{sect}.{cls.name}]` | `{key}` |" in text, (cls.name, key)
    # allowed values come from the declarations themselves
    assert "| `frames` | integer | `10` | >= 1 and <= 10000 |" in text
    assert "registered: brute-force, clustered" in text


def test_a_key_declared_without_a_description_fails_the_generator(monkeypatch):
    from harness import config
    monkeypatch.setitem(config.PROTOCOL, "new_knob", config.Knob("new_knob", config.as_int, 1, ""))
    with pytest.raises(KeyError, match="new_knob"):
        spec_reference.reference()
