"""docs/adding-a-technique.md works as written: the shell lines of its "Try the example" block,
run in a scratch copy of the tree, register examples/my_technique and `compare` measures it
against brute force within the suite's tolerance."""
import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from harness.metrics import MAX_ABS_TOL as TOL  # the agreement rule

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "adding-a-technique.md"


def doc_steps() -> list[str]:
    """The command lines of the first ```sh block after the "Try the example" heading."""
    text = DOC.read_text()
    section = text[text.index("## Try the example"):]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block, "the doc's example has no ```sh block"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


def test_the_doc_example_registers_and_matches_brute_force(tmp_path):
    tree = tmp_path / "tree"
    for d in ("harness", "techniques", "shaders", "examples", "docs"):
        shutil.copytree(ROOT / d, tree / d, ignore=shutil.ignore_patterns("__pycache__"))
    assert not (tree / "techniques" / "sphere_cull.py").exists()
    steps = doc_steps()
    assert [s.split()[0] for s in steps] == ["cp", "cp", "decalbench", "decalbench"], steps
    outputs = []
    for step in steps:
        argv = shlex.split(step)
        if argv[0] == "decalbench":  # the installed entry point is this interpreter's harness.entry
            argv = [sys.executable, "-m", "harness.entry", *argv[1:]]
        r = subprocess.run(argv, cwd=tree, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"{step}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        outputs.append(r.stdout)
    assert "decals/sphere-cull" in outputs[2] and "--param decals.sphere-cull.radius_scale=1.0" in outputs[2]
    assert "sphere-cull" in outputs[3]
    rows = json.loads((tree / "out" / "compare.json").read_text())["rows"]
    by = {(r["technique"], r["mode"]): r for r in rows if r["kind"] == "decals"}
    for mode in ("ordered", "layered-wboit"):
        mine, bf = by[("sphere-cull", mode)], by[("brute-force", mode)]
        assert mine["status"] == "ok", mine["status"]
        assert mine["max_abs"] <= TOL, mine
        assert mine["decal_overlaps"] == bf["decal_overlaps"] > 0
        assert mine["decal_candidates"] < bf["decal_candidates"]  # the sphere test rejected some
    # the harness read the technique from the copied tree, not from this one
    assert not (ROOT / "techniques" / "sphere_cull.py").exists()
