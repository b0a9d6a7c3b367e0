"""The Ikkala comparison table: ratios from the right passes and orders, the paper's rows beside
ours with both devices named (on a synthetic results table: no GPU)."""
import json

import pandas as pd

from harness.ikkala import PAPER, comparison, count_table


def _rows():
    rows = []
    def add(tech, order, n, pass_, ms):
        rows.append({"light_technique": tech, "light_params": json.dumps({"order": order}) if order else "",
                     "lights": n, "pass": pass_, "median": ms, "status": "ok"})
    for n, k in ((1024, 1.0), (65536, 4.0)):
        add("implicit-grid", "blend", n, "frame/total", 30 * k); add("implicit-grid", "blend", n, "frame/shading", 20 * k)
        add("implicit-grid", "blend", n, "frame/lights/build", 2 * k)
        add("implicit-grid", "morton", n, "frame/total", 12 * k); add("implicit-grid", "morton", n, "frame/shading", 5 * k)
        add("implicit-grid", "morton", n, "frame/lights/build", 1 * k)
        add("ray-query", None, n, "frame/total", 40 * k); add("ray-query", None, n, "frame/lights/build", 3 * k)
    return pd.DataFrame(rows)


def test_comparison_ratios_and_devices():
    text = comparison(_rows(), "lights", "Some GPU")
    assert PAPER["device"] + " | 65536 lights |" in text and "| Some GPU | 65536 |" in text
    assert "| sorted / unsorted, render | 0.353" in text and "| 0.25 (both" in text      # 20 / 80
    assert "| sorted / unsorted, total | 0.36 | 0.4 |" in text                              # 48 / 120
    assert "~2.9 (decal TLAS, tens of thousands) | 3 (sorted grid), 1.5 (unsorted)" in text  # 12/4, 12/8
    assert "CPU driver" not in text
    assert "CPU driver" in comparison(_rows(), "lights", "llvmpipe (LLVM 15)")


def test_count_table_columns_by_order():
    t = count_table(_rows(), "lights")
    assert t.splitlines()[0] == "| lights | implicit-grid/blend | implicit-grid/morton | ray-query |"
    assert "| 65536 | 120 | 48 | 160 |" in t
