"""One declaration per knob, protocol key and technique parameter (harness.schema Knob): what a
declaration turns into (a flag, a checked sweep key, a documented key, a Point field), and the
point ids the committed results folders resume by."""
import argparse
import csv
import json
from pathlib import Path

import pytest

from harness import config, spec_reference
from harness.cli import main as cli
from harness.point import Point, point_class, point_id
from harness.schema import Checked, ConfigError, Knob
from harness.sweep import SweepError, parse_spec

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _committed_folders():
    """Every committed sweep folder whose run.json holds a sweep spec, with its results.csv."""
    out = []
    for run in sorted(RESULTS.rglob("run.json")):
        spec = json.loads(run.read_text()).get("spec")
        if isinstance(spec, dict) and "axes" in spec and (run.parent / "results.csv").exists():
            out.append(run.parent)
    return out


def test_the_committed_folders_keep_their_point_ids():
    """Ids computed now from each folder's own run.json spec are those its results.csv and
    done.jsonl were written with (a folder resumes by them)."""
    folders = _committed_folders()
    assert len(folders) >= 10, folders  # the paper, accuracy, dynamic, ikkala and GPU runs
    late = set()
    for folder in folders:
        spec = json.loads((folder / "run.json").read_text())["spec"]
        points = parse_spec({k: v for k, v in spec.items() if k != "source"}, str(folder)).points()
        ids = {p["point_id"] for p in points}
        with open(folder / "results.csv", newline="") as f:
            written = {row["point_id"] for row in csv.DictReader(f)}
        assert written == ids, folder
        done = folder / "done.jsonl"
        if done.exists():
            assert {json.loads(ln)["point_id"] for ln in done.read_text().splitlines() if ln.strip()} <= ids, folder
        late |= {k for p in points for k, knob in config.KNOB.items() if knob.since > 1 and p[k] != knob.default}
    # the migration is exercised: some folders set a knob of a later schema (moving scenes, ...)
    assert {"moving", "spawn_per_frame"} <= late, late


def _first_schema_id(p: dict) -> str:
    """The id a sweep of the first axis schema wrote: a hash of its knobs and the parameters."""
    import hashlib
    key = {k: p[k] for k, knob in config.KNOB.items() if knob.since == 1}
    key.update(decal_params=p["decal_params"], light_params=p["light_params"])
    return hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]


def test_a_later_knob_at_its_default_leaves_the_id_as_an_older_schema_made_it():
    p = Point(decals=10, decal_size=0.25, decal_params={"k": 4}).to_dict()
    assert p["point_id"] == _first_schema_id(p)
    moving = Point(decals=10, decal_size=0.25, decal_params={"k": 4}, moving=0.5)  # schema 6: set, it names the point
    assert moving.point_id != p["point_id"]
    assert Point(decals=10, decal_size=0.25, decal_params={"k": 4}, seed=1).point_id != p["point_id"]


def test_a_point_is_typed_and_gives_its_scene_frame_and_label():
    spec = parse_spec({"fixed": {"resolution": "64x36", "decal_size": 1, "shading": "forward"},
                       "axes": {"decals": [3]}, "decal_params": {"clustered": {"tile": 8}}}, "t.toml")
    pt = spec.points()[0]
    assert isinstance(pt, Point) and Point.of(pt) is pt  # checked when the spec made it: not again
    assert Point.of(pt.to_dict()) == pt and pt.decal_size == 1.0 and isinstance(pt.decal_size, float)
    with pytest.raises(TypeError):
        pt.decal_params["tile"] = 4  # its parameters are read-only too
    with pytest.raises(AttributeError):
        pt.decals = 4  # frozen
    s = pt.scene_spec()
    assert (s.width, s.height, s.decals, s.decal_size) == (64, 36, 3, 1.0)
    cfg = pt.frame_config(counters=False)
    # depth_format and motion (later knobs at their defaults) stay out; shading (set) is in
    assert cfg == {"decals": "brute-force", "lights": "brute-force", "blend": "ordered", "falloff": "windowed",
                   "tau": config.KNOB["tau"].default, "shading": "forward", "counters": False,
                   "decal_params": None, "light_params": None}
    assert pt.label() == "64x36 brute-force/ordered 3d@1"
    frame = pt.frame(counters=False)  # the FrameConfig of those arguments, checked once and kept
    assert frame is pt.frame(counters=False) and frame.shading == "forward" and not frame.counters
    assert pt.frame(counters=True).counters and pt.frame(counters=True).decal_params is frame.decal_params
    with pytest.raises(AttributeError):
        frame.blend = "layered-wboit"  # frozen


def test_the_defaults_agree_where_they_are_used():
    from harness.measure import Protocol
    from harness.render.frame_config import FrameConfig
    from harness.workload import SceneSpec
    proto = Protocol()
    assert {k: getattr(proto, k) for k in Protocol.__dataclass_fields__} == \
        {k: config.PROTOCOL[k].default for k in Protocol.__dataclass_fields__}
    assert proto.frames == 10
    frame = FrameConfig()
    for knob in config.frame_knobs():
        assert getattr(frame, knob.frame) == knob.default, knob.name
    scene = SceneSpec()
    assert (scene.width, scene.height) == config.parse_resolution(config.KNOB["resolution"].default)
    for knob in config.KNOB.values():
        if knob.scene and knob.name != "resolution":
            assert getattr(scene, knob.name) == knob.default, knob.name


def test_the_frame_checks_are_the_declarations():
    from harness.render.frame_config import FrameConfig
    from techniques.base import TechniqueError
    # checked when the configuration is made: nothing below it checks again
    with pytest.raises(TechniqueError, match=r"^reflection_bounces = 9: must be >= 1 and <= 8$"):
        FrameConfig(reflection_bounces=9)
    with pytest.raises(TechniqueError, match=r"^tau = nan: expected a finite number > 0$"):
        FrameConfig(tau=float("nan"))
    with pytest.raises(TechniqueError, match=r"^depth_format = 'd8': must be one of d32, d24s8, d16$"):
        FrameConfig(depth_format="d8")
    with pytest.raises(TechniqueError, match=r"^decals/clustered: parameter capacity = 0: must be >= 1"):
        FrameConfig(decals="clustered", decal_params={"capacity": 0})


def test_every_flag_of_a_knob_is_parsed_by_the_one_action():
    from harness.scene_args import add_scene_args
    p = argparse.ArgumentParser()
    add_scene_args(p)
    checked = {a.dest for a in p._actions if isinstance(a, Checked)}
    assert {"decals", "resolution", "tau", "frames", "device", "reflection_roughness", "reflection_bounces"} <= checked
    assert checked == {a.dest for a in p._actions if a.dest in config.KNOB or a.dest in config.FRAME_OPTIONS
                       or a.dest in config.PROTOCOL or a.dest in config.COMMAND_OPTIONS}


# -- adding a knob or a parameter is one declaration ----------------------------------------------------
@pytest.fixture
def throwaway_knob(monkeypatch):
    knob = Knob("grain", config.as_int, 3, "a throwaway scene knob for the test", low=1, high=9, since=9,
                scene=True)
    monkeypatch.setitem(config.KNOB, "grain", knob)
    return knob


def test_a_declared_knob_is_a_flag_a_checked_sweep_key_a_documented_key_and_a_point_field(throwaway_knob,
                                                                                          capsys):
    # a flag of the commands that build a scene
    assert cli(["render", "--grain", "12", "--resolution", "32x18"]) == 2
    assert "--grain 12: must be >= 1 and <= 9" in capsys.readouterr().err
    from harness.scene_args import add_scene_args
    p = argparse.ArgumentParser()
    add_scene_args(p)
    assert p.parse_args(["--grain", "4"]).grain == 4 and p.parse_args([]).grain == 3
    # a sweep key, checked
    with pytest.raises(SweepError, match=r"t\.toml: \[axes\] grain = 0: must be >= 1 and <= 9"):
        parse_spec({"axes": {"grain": [0, 2]}}, "t.toml")
    pts = parse_spec({"axes": {"grain": [3, 5], "decals": [1]}}, "t.toml").points()
    assert [q["grain"] for q in pts] == [3, 5]
    # at its default the later knob leaves the ids as they were
    base = {k: v for k, v in pts[0].items() if k not in ("grain", "point_id")}
    config.KNOB.pop("grain")
    assert point_id(base) == pts[0]["point_id"] != pts[1]["point_id"]
    config.KNOB["grain"] = throwaway_knob
    # documented
    assert "| `grain` | `--grain` | integer | `3` | >= 1 and <= 9 | a throwaway scene knob for the test |" \
        in spec_reference.reference()
    # a field of the typed point
    assert point_class(config.KNOB.values())(grain=7).grain == 7


def test_a_declared_technique_parameter_is_checked_everywhere_and_documented(monkeypatch):
    import techniques
    from harness.config import parse_params
    from techniques.base import Param
    cls = techniques.get("decals", "brute-force")
    monkeypatch.setitem(cls.params, "spread", Param(0.5, "a throwaway parameter for the test", low=0, high=1))
    assert parse_params(["decals.brute-force.spread=0.25"]) == {("decals", "brute-force"): {"spread": 0.25}}
    with pytest.raises(ValueError, match=r"decals/brute-force: parameter spread = 2: must be >= 0 and <= 1"):
        parse_params(["decals.brute-force.spread=2"])
    with pytest.raises(SweepError, match=r"\[decal_params.brute-force\] .*spread = 'x': expected a number"):
        parse_spec({"axes": {"decals": [1]}, "decal_params": {"brute-force": {"spread": ["x"]}}}, "t.toml")
    pts = parse_spec({"axes": {"decals": [1]}, "decal_params": {"brute-force": {"spread": [0.1, 0.2]}}},
                     "t.toml").points()
    assert [q["decal_params"] for q in pts] == [{"spread": 0.1}, {"spread": 0.2}]
    assert "| `[decal_params.brute-force]` | `spread` | number | `0.5` | >= 0 and <= 1 |" in spec_reference.reference()


def test_a_knob_refuses_what_it_does_not_take_naming_it():
    k = Knob("moving", config.as_float, 0.0, "", low=0, high=1)
    assert k.validate(1) == 1.0
    for v, msg in ((True, "expected a number >= 0 and <= 1"), ("a", "expected a number >= 0 and <= 1"),
                   (1.5, "must be >= 0 and <= 1"), (float("inf"), "expected a finite number")):
        with pytest.raises(ConfigError, match="^" + "moving = " + repr(v).replace("(", r"\(") + ": " + msg):
            k.validate(v)
    with pytest.raises(ConfigError, match=r"^--moving 'x': expected a number >= 0 and <= 1$"):
        k.from_text("x")


def commands() -> dict:
    """{command: its argparse parser} of `decalbench`, "decalbench" the top-level one."""
    from harness.cli import build_parser
    top = build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return {"decalbench": top, **sub.choices}


def test_every_option_of_every_command_says_what_it_does():
    missing = [f"{name} {'/'.join(a.option_strings)}" for name, p in commands().items() for a in p._actions
               if a.option_strings and not (a.help or "").strip()]
    assert missing == []
