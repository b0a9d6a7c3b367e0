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


def test_the_reference_opens_with_an_example_spec_that_runs_as_written(tmp_path):
    import re
    import tomllib
    from harness.sweep.spec import load_spec
    text = DOC.read_text()
    block = re.search(r"## Example\n\n```toml\n(.*?)```\n\n.*? measures its (\d+) points", text, re.S)
    assert block, "docs/specs.md has no example spec"
    example = tmp_path / "arena-decals.toml"
    example.write_text(block.group(1))
    spec = load_spec(example)
    assert len(spec.points()) == int(block.group(2))
    data = tomllib.loads(block.group(1))
    assert {"protocol", "fixed", "axes"} <= set(data) and any(k.endswith(("_params", "_axes")) for k in data)


def test_a_light_parameter_is_told_in_terms_of_lights():
    import re
    import techniques
    for cls in techniques.all_techniques():
        if cls.kind == "lights":
            for key, prm in cls.params.items():
                assert not re.search(r"decal|blending|wboit", prm.help), (cls.name, key, prm.help)
