"""The Ikkala comparison table: the implicit grid's four variants (sorted/unsorted x with/without
hierarchy) each beside the paper's Table 2 row of the same name, the ratios from the right passes
over the like-for-like row, both devices named; the decal section quotes the paper's decal
numbers, not the light table (on a synthetic results table: no GPU)."""
import json

import pandas as pd
import pytest

from harness.ikkala import PAPER_DEVICE, PAPER_ROWS, comparison, count_table
from harness.sweep.spec import load_spec

# our (build, shading, total) ms at the largest count, per (order, hierarchy)
OURS = {("blend", False): (2, 25, 40), ("blend", True): (3, 20, 30),
        ("morton", False): (1, 16, 24), ("morton", True): (1.5, 5, 12)}


def _rows(kind="lights"):
    rows = []
    tech_col, params_col = f"{kind[:-1]}_technique", f"{kind[:-1]}_params"

    def add(tech, params, n, pass_, ms):
        rows.append({tech_col: tech, params_col: json.dumps(params) if params else "", kind: n, "pass": pass_,
                     "median": ms, "status": "ok"})
    for n, k in ((1024, 1.0), (65536, 4.0)):
        for (order, hier), (b, sh, tot) in OURS.items():
            params = {"order": order, "hierarchy": hier}
            add("implicit-grid", params, n, f"frame/{kind}/build", b * k)
            add("implicit-grid", params, n, "frame/shading", sh * k)
            add("implicit-grid", params, n, "frame/total", tot * k)
        add("ray-query", None, n, "frame/total", 40 * k)
        add("ray-query", None, n, f"frame/{kind}/build", 3 * k)
    return pd.DataFrame(rows)


def test_four_rows_beside_the_papers():
    text = comparison(_rows(), "lights", "Some GPU")
    assert f"Paper: 65536 lights on {PAPER_DEVICE}; ours: 65536 lights on Some GPU." in text
    # each of our rows beside the paper's row of the same name (build = the sum of its steps)
    assert "| unsorted, without hierarchy | 0.11 | 25.2 | 25.3 | 8 | 100 | 160 |" in text
    assert "| unsorted, with hierarchy | 0.131 | 30.2 | 30.3 | 12 | 80 | 120 |" in text
    assert "| Morton-sorted, without hierarchy | 0.178 | 28.4 | 28.6 | 4 | 64 | 96 |" in text
    assert "| Morton-sorted, with hierarchy | 0.211 | 8.9 | 9.1 | 6 | 20 | 48 |" in text


def test_ratios_over_the_like_for_like_row():
    text = comparison(_rows(), "lights", "Some GPU")
    # sorted-with over unsorted-with: the paper's 8.9 / 30.2 and 9.1 / 30.3; ours 20 / 80, 48 / 120
    assert ("| Morton-sorted, with hierarchy / unsorted, with hierarchy (like for like) "
            "| 0.295 | 0.25 | 0.3 | 0.4 |") in text
    assert "| unsorted, without hierarchy / unsorted, with hierarchy | 0.834 | 1.25 | 0.835 | 1.33 |" in text
    # the hierarchy's own effect on the sorted grid: with / without
    assert "| Morton-sorted, with hierarchy / Morton-sorted, without hierarchy | 0.313 | 0.312 | 0.318 | 0.5 |" in text
    assert text.count("like for like") == 1
    assert "0.353" not in text  # the old mismatched ratio (sorted-with over unsorted-without)
    assert "`frame/gbuffer` raster pass" in text and "ray tracing the frame" in text
    assert "CPU driver" not in text
    assert "CPU driver" in comparison(_rows(), "lights", "llvmpipe (LLVM 15)")


def test_decal_section_quotes_no_light_numbers():
    text = comparison(_rows("decals"), "decals", "Some GPU")
    assert "lights" not in text and "30.2" not in text and "9.1" not in text
    assert "| Morton-sorted, with hierarchy | 6 | 20 | 48 |" in text
    assert "0.1–0.2 ms" in text and "~2.9x faster than the decal TLAS" in text
    assert "the ray-query TLAS build takes 12 ms, 2x the sorted grid's build and 1x the unsorted one's" in text


def test_count_table_columns_by_variant():
    t = count_table(_rows(), "lights")
    assert t.splitlines()[0] == ("| lights | implicit-grid/blend/flat | implicit-grid/blend | "
                                 "implicit-grid/morton/flat | implicit-grid/morton | ray-query |")
    assert "| 65536 | 160 | 120 | 96 | 48 | 160 |" in t
    # rows recorded before the switch existed are the grid with its coarse level
    old = _rows().assign(light_params=lambda d: d["light_params"].str.replace(', "hierarchy": true', ""))
    assert "implicit-grid/blend |" in count_table(old, "lights")


@pytest.mark.parametrize("spec", ["ikkala-lavapipe.toml#lights", "ikkala-lavapipe.toml#decals",
                                  "ikkala-gpu.toml#lights", "ikkala-gpu.toml#decals", "ikkala-point-gpu.toml"])
def test_specs_sweep_the_four_variants(spec):
    s = load_spec(spec)
    kind = "light" if "lights" in s.name or "point" in s.name else "decal"
    got = {(p[f"{kind}_params"]["order"], p[f"{kind}_params"]["hierarchy"])
           for p in s.points() if p[f"{kind}_technique"] == "implicit-grid"}
    assert got == set(PAPER_ROWS)


def test_ikkala_takes_paper_s_run_flags_and_says_which_spec_it_runs(monkeypatch, tmp_path):
    from harness import cli, gpu, ikkala, sweep
    from test_schema import commands
    parsers = commands()
    flags = {name: {o for a in parsers[name]._actions for o in a.option_strings} for name in ("paper", "ikkala")}
    assert {"--device", "--rounds", "--frames", "--resolution"} <= flags["ikkala"] & flags["paper"]
    gpu_spec = load_spec("ikkala-gpu.toml#lights")
    text = " ".join(parsers["ikkala"].format_help().split())
    assert (f"Without --quick it runs the GPU spec (ikkala-gpu.toml: {gpu_spec.fixed['resolution']}, "
            f"{gpu_spec.protocol['frames']} frames x {gpu_spec.protocol['rounds']} rounds)") in text

    opened, ran = [], []

    class Context:
        def __init__(self, device=None):
            opened.append(device)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False
    monkeypatch.setattr(gpu, "Context", Context)
    monkeypatch.setattr(sweep, "run_sweep", lambda spec, out, ctx=None, **kw: ran.append((spec, out, ctx)))
    monkeypatch.setattr(ikkala, "write_report", lambda out, quick: out / "table.md")
    assert cli.main(["ikkala", "--quick", "--out", str(tmp_path), "--device", "llvm", "--resolution", "64x36",
                     "--frames", "2", "--rounds", "4"]) == 0
    assert opened == ["llvm"]  # one context for both sweeps
    assert [(out.name, s.fixed["resolution"], s.protocol["frames"], s.protocol["rounds"]) for s, out, _ in ran] == \
        [("lights", "64x36", 2, 4), ("decals", "64x36", 2, 4)]
    assert len({id(ctx) for *_, ctx in ran}) == 1
