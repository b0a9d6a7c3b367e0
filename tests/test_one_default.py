"""One default and one bound per knob: the flags of every subcommand that take a count of frames
or rounds, a resolution or a device are the declared knobs (harness.config), no code in the tree
writes a second default for them (nor the scene files for a decal's or light's options), and an
out-of-range value gets the one check's message from every command, a spec and a scene file."""
import argparse
import ast
import contextlib
import io
from pathlib import Path

import pytest

from harness import config, sweep
from harness.cli import build_parser, main as cli
from harness.scene import item_knobs as items
from harness.schema import Checked

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ("--frames", "--rounds", "--warmup", "--resolution", "--device")
# parameter names that carry these knobs (and the warm-up's) through function signatures
COUNTS = {"frames", "rounds", "warmup", "min_frames", "min_ms", "tol", "max_s", "warmup_tol", "warmup_ms",
          "warmup_max_s", "width", "height"}
TEXTS = {"resolution", "device"}
DECLARED = [*config.KNOB.values(), *config.FRAME_OPTIONS.values(), *config.PROTOCOL.values(),
            *config.COMMAND_OPTIONS.values()]


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _knob_actions():
    for name, p in _subcommands().items():
        for action in p._actions:
            if set(action.option_strings) & {*FLAGS, "--calibrate"}:
                yield name, action


def test_every_such_flag_is_a_declared_knob_with_its_default():
    seen = set()
    for name, action in _knob_actions():
        where = f"decalbench {name} {action.option_strings[0]}"
        assert isinstance(action, Checked), f"{where}: not parsed by its declaration"
        assert any(action.knob is k for k in DECLARED), f"{where}: a knob declared outside harness.config"
        # an override flag defaults to None: the spec's value (the declared default) holds
        assert action.default in (action.knob.default, None), f"{where}: default {action.default!r}"
        seen.add((name, action.option_strings[0]))
    for flag_of in [("sweep", "--frames"), ("slurm", "--rounds"), ("regress", "--frames"), ("paper", "--resolution"),
                    ("render", "--device"), ("refit-decay", "--frames"), ("doctor", "--calibrate"),
                    ("ikkala", "--device")]:
        assert flag_of in seen, flag_of  # the walk above saw the parsers it checks


def test_refit_decay_help_states_its_default():
    text = _subcommands()["refit-decay"].format_help()
    assert f"(default {config.COMMAND_OPTIONS['motion_frames'].default})" in " ".join(text.split())


def _parameter_defaults(fn: ast.FunctionDef) -> list[tuple[ast.arg, ast.AST | None]]:
    """(parameter, its default) of every parameter of `fn` that has one (keyword-only: None where not)."""
    a = fn.args
    pos = a.posonlyargs + a.args
    return [*zip(pos[len(pos) - len(a.defaults):], a.defaults), *zip(a.kwonlyargs, a.kw_defaults)]


def _second_defaults(tree: ast.AST, path: str) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for arg, d in _parameter_defaults(node):
                if not isinstance(d, ast.Constant) or d.value is None or isinstance(d.value, bool):
                    continue
                v = d.value
                # a light's height above a surface is a length, not a frame's height in pixels
                if (arg.arg in COUNTS and isinstance(v, int)) or (arg.arg in COUNTS - {"height"} and
                                                                  isinstance(v, float)) or \
                        (arg.arg in TEXTS and isinstance(v, str)):
                    out.append(f"{path}:{node.lineno} {node.name}({arg.arg}={v!r})")
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr == "add_argument" and node.args and isinstance(node.args[0], ast.Constant) \
                    and node.args[0].value in FLAGS:
                out.append(f"{path}:{node.lineno} add_argument({node.args[0].value!r}) outside the declarations")
            if node.func.attr == "set_defaults":
                out += [f"{path}:{node.lineno} set_defaults({k.arg}=...)" for k in node.keywords
                        if k.arg in COUNTS | TEXTS]
    return out


# The files that read the declared item knobs (harness.scene.item_knobs): a decal or light option
# there takes its default from the declaration, never from a literal.
ITEM_FILES = ("harness/scene/toml_scene.py", "harness/scene/scatter.py")
ITEM_KEYS = {*items.GENERATED_DECALS, *items.GENERATED_LIGHTS, *items.DECAL_COLUMNS, "color", "half_extents"}


def _literal(node: ast.AST) -> bool:
    """A value written in the code: a number or true/false, a list of them, or np.array / np.ones of them."""
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, float))  # bool is an int
    if isinstance(node, (ast.List, ast.Tuple)):
        return bool(node.elts) and all(_literal(e) for e in node.elts)
    if isinstance(node, ast.Call):
        return bool(node.args) and all(_literal(a) for a in node.args) and not node.keywords
    return False


def _item_defaults(tree: ast.AST, path: str) -> list[str]:
    """Literal defaults of item options: a parameter named like one, or a call that reads a key
    named like one (`t.num(tbl, "size", "decals", 0.5)`, `col("layer", 0, ...)`) with a literal default."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for arg, d in _parameter_defaults(node):
                if arg.arg in ITEM_KEYS and d is not None and _literal(d):
                    out.append(f"{path}:{node.lineno} {node.name}({arg.arg}={ast.unparse(d)})")
        if isinstance(node, ast.Call):
            keys = [i for i, x in enumerate(node.args) if isinstance(x, ast.Constant) and x.value in ITEM_KEYS]
            if not keys:
                continue
            given = [x for x in node.args[keys[0] + 1:] if isinstance(x, ast.Constant) and _literal(x)]
            given += [k.value for k in node.keywords if k.arg == "default" and _literal(k.value)]
            out += [f"{path}:{node.lineno} {node.args[keys[0]].value!r} read with the default {ast.unparse(g)}"
                    for g in given]
    return out


def test_no_second_default_in_the_tree():
    found = []
    for folder in ("harness", "techniques", "scripts"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = str(path.relative_to(ROOT))
            if rel != "harness/config.py":  # the declarations themselves
                tree = ast.parse(path.read_text())
                found += _second_defaults(tree, rel)
                if rel in ITEM_FILES:
                    found += _item_defaults(tree, rel)
    assert not found, "\n".join(found)


def test_the_scan_sees_a_second_default():
    text = ("def timed(ctx, frames=30): pass\n"
            "p.add_argument('--rounds', type=int, default=2)\np.set_defaults(fn=f, frames=1000)\n"
            "def shot(width: int = 640, height: int = 480, light_height: float = 0.1): pass\n")
    assert len(_second_defaults(ast.parse(text), "t.py")) == 5
    items_text = ("def scatter(scene, n, size=0.5, layers=1, visible_only=True, visible=None, sampler=None): pass\n"
                  "v = t.num(dt, 'size_jitter', 'decals', 0.0)\nw = col('weight', 1.0, np.float32)\n"
                  "h = t.array(dt, 'half_extents', 'decals', [(n, 3), (3,)], default=np.array([0.25, 0.25, 0.1]))\n"
                  "c = t.array(lt, 'color', 'lights', [(n, 3)], default=np.ones(3))\n"
                  "ok = t.knob(dt, 'size', 'decals', K.DECAL_SIZE)\n")
    assert len(_item_defaults(ast.parse(items_text), "t.py")) == 7


BAD = {"--frames": ("0", config.PROTOCOL["frames"]), "--rounds": ("0", config.PROTOCOL["rounds"]),
       "--resolution": ("0x0", config.KNOB["resolution"])}
REQUIRED = {"sweep": ["paper-quick"], "slurm": ["paper-quick", "--shards", "1"]}


def _cases():
    for name, action in _knob_actions():
        flag = action.option_strings[0]
        if flag in BAD:
            yield name, flag, *BAD[flag]
    yield "doctor", "--calibrate", "0x0", config.KNOB["resolution"]


@pytest.mark.parametrize("command,flag,value,knob", list(_cases()), ids=lambda v: getattr(v, "name", v))
def test_an_out_of_range_flag_gets_the_one_message(command, flag, value, knob):
    with pytest.raises(config.ConfigError) as want:
        knob.from_text(value, flag)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli([command, *REQUIRED.get(command, []), flag, value]) == 2
    assert err.getvalue() == f"decalbench: error: {want.value}\n"


def test_a_spec_key_gets_the_same_message():
    knob = config.PROTOCOL["frames"]
    with pytest.raises(sweep.SweepError) as err:
        sweep.parse_spec({"protocol": {"frames": 0}}, "t.toml")
    assert str(err.value).endswith(f"frames = 0: {knob.problem(0)}"), err.value
    with contextlib.redirect_stderr(io.StringIO()) as e:
        cli(["render", "--frames", "0"])
    assert e.getvalue().strip().endswith(f"--frames 0: {knob.problem(0)}")


def test_a_knob_out_of_range_gets_one_message_from_a_spec_a_flag_a_point_and_a_scene_file(tmp_path):
    from harness.point import Point
    from harness.schema import ConfigError
    knob = config.KNOB["decals"]
    problem = knob.problem(-1)
    assert problem
    with pytest.raises(sweep.SweepError) as err:
        sweep.parse_spec({"fixed": {"decals": -1}}, "t.toml")
    assert str(err.value).endswith(f"decals = -1: {problem}"), err.value
    with pytest.raises(ConfigError) as err:
        Point.of({"decals": -1})  # a point made by hand is checked by the same declaration
    assert str(err.value) == f"point: decals = -1: {problem}"
    with contextlib.redirect_stderr(io.StringIO()) as e:
        assert cli(["render", "--decals=-1"]) == 2
    assert e.getvalue().strip().endswith(f"--decals -1: {problem}")
    # a scene file's [decals] count is the same knob: the file and its key named, the same problem
    scene = tmp_path / "bad.toml"
    scene.write_text('base = "floor"\n[decals]\ncount = -1\n')
    with contextlib.redirect_stderr(io.StringIO()) as e:
        assert cli(["render", "--scene", str(scene)]) == 2
    out = e.getvalue()
    assert out.count("\n") == 1 and out.endswith(f" error: {scene}: decals.count = -1: {problem}\n"), out


@pytest.mark.parametrize("key, table, value", [("decal_size", "decals", "size = -0.5"),
                                               ("layers", "decals", "layers = 9"),
                                               ("light_intensity", "lights", "intensity = -1.0"),
                                               ("seed", "lights", "seed = -3")])
def test_a_scene_file_key_gets_its_knobs_message(tmp_path, key, table, value):
    """A scene file's generated [decals] / [lights] keys are the run's knobs under the file's names:
    the flag and the file say the same problem."""
    from harness.scene import SceneError, load_scene
    knob = config.KNOB[key]
    name, v = (x.strip() for x in value.split("="))
    problem = knob.problem(float(v) if "." in v else int(v))
    assert problem
    with contextlib.redirect_stderr(io.StringIO()) as e:
        assert cli(["render", f"{knob.cli_flag}={v}"]) == 2
    assert e.getvalue().strip().endswith(f"{knob.cli_flag} {v}: {problem}")
    scene = tmp_path / "bad.toml"
    scene.write_text(f'base = "floor"\n[{table}]\ncount = 5\n{value}\n')
    with pytest.raises(SceneError) as err:
        load_scene(str(scene))
    assert str(err.value) == f"{scene}: {table}.{name} = {v}: {problem}"
