"""The regression gate's matrices are spec files (harness/specs/regress-*.toml) read by the sweep's
spec parser; the matrix dict derived from them is the one the workers of older baseline commits
read, so it must stay the dict those commits wrote by hand."""
import pytest

import techniques
from harness import regress_matrix
from harness.sweep import SweepError, load_spec

# The wire format as the baselines before the spec files hard-coded it (harness/regress_worker.py
# MATRICES): the derived dicts must equal these, key for key.
WIRE = {
    "full": {
        "resolution": "160x90", "decal_size": 0.5, "decal_counts": [100, 1000], "light_counts": [100, 1000],
        "rotations": [0.0], "as_rotations": [0.0, 45.0], "blend": "ordered", "falloff": "windowed",
        "decal_techniques": None, "light_techniques": None,
        "moving": {"decals": 1000, "moving": 0.5, "spawn_per_frame": 10,
                   "techniques": ["ray-query", "ray-tracing-pipeline"], "updates": ["rebuild", "refit"]},
        "rounds": 10, "frames": 3, "warmup": 1,
    },
    "quick": {
        "resolution": "96x64", "decal_size": 0.5, "decal_counts": [100], "light_counts": [],
        "rotations": [0.0], "as_rotations": [0.0], "blend": "ordered", "falloff": "windowed",
        "decal_techniques": ["brute-force", "ray-query"], "light_techniques": [],
        "rounds": 10, "frames": 3, "warmup": 1,
    },
}


@pytest.mark.parametrize("name", regress_matrix.MATRIX_NAMES)
def test_the_spec_files_give_the_wire_format(name):
    m = regress_matrix.matrix(name)
    assert m == WIRE[name]
    assert [type(v) for v in m.values()] == [type(WIRE[name][k]) for k in m]  # 0.5, not 1/2 as an int


@pytest.mark.parametrize("name", regress_matrix.MATRIX_NAMES)
def test_each_section_is_a_spec_like_any_other(name):
    path = regress_matrix.matrix_file(name)
    for section in regress_matrix.SECTIONS:
        if f"[{section}]" in path.read_text():
            assert load_spec(f"{path}#{section}").points()  # the sweep's parser and its points


def test_the_full_matrix_tilts_every_decal_technique_that_builds_acceleration_structures():
    # the worker tilts each of them by as_rotations; the file names them, so it says what is measured
    spec = load_spec(f"{regress_matrix.matrix_file('full')}#decals")
    built = {n for n in techniques.names("decals") if "acceleration_structure" in techniques.get("decals", n).requires}
    assert set(spec.decal_axes) == built


@pytest.mark.parametrize("text, words", [
    ('[decals]\n[decals.axes]\ndecals = [1]\nresolution = ["8x8", "16x16"]\n', "holds one resolution"),
    ('[decals]\n[decals.axes]\ndecals = [1]\n[lights]\n[lights.protocol]\nrounds = 2\n[lights.axes]\nlights = [1]\n',
     "the gate's protocol is the first section's"),
    ('[decals]\n[decals.axes]\ndecals = [1]\n[decals.fixed]\nseed = 3\n', "seed: not part of the gate's matrix"),
    ('[decals]\n[decals.axes]\ndecals = [1]\n[decals.decal_axes.clustered]\nrotation_deg = [45.0]\n',
     "acceleration structures"),
    ('[decals]\n[decals.axes]\ndecals = [1]\n[lights]\n[lights.fixed]\nresolution = "8x8"\n[lights.axes]\n'
     'lights = [1]\n', "resolution: the gate's matrix holds one value"),
    ('[decals]\n[decals.axes]\ndecals = [-1]\n', "decals = -1: must be >= 0"),  # the spec parser's own check
])
def test_what_the_wire_cannot_carry_is_refused_by_name(tmp_path, monkeypatch, text, words):
    monkeypatch.setattr(regress_matrix, "matrix_file", lambda name: tmp_path / f"regress-{name}.toml")
    (tmp_path / "regress-quick.toml").write_text(text)
    with pytest.raises(SweepError) as err:
        regress_matrix.matrix("quick")
    assert words in str(err.value) and "\n" not in str(err.value), err.value
