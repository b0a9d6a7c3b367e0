"""The hard cases: scenes where a technique is most likely to go wrong, and a runner that renders
each with every registered technique that can run and measures it against brute force and the
float64 CPU evaluation (harness.reference64).

    python -m harness.hardcases --out docs/hard_cases.md      # the table in docs/hard_cases.md
    python -m harness.hardcases --case far-from-origin        # one case, table on stdout

cases: the case data (Case, Variant, the scene helpers, CASES / CASE_BY_KEY).
runner: rendering and measuring (run_case), the markdown table, the command line.
This package re-exports both modules' public names.
"""
from harness.hardcases.cases import (CASE_BY_KEY, CASES, CENTRE, SINGLE_MATERIAL, UP, H, W, Case, Variant,
                                     bad_inputs, degenerate_decals, flat_material, floor, floor_points,
                                     make_decals, make_lights, opposite_pair, translate)
from harness.hardcases.runner import (BAD_FRACTION, MAX_ABS_TOL, NOTES, format_rows, main, run_case,
                                      techniques_for, write_table)

__all__ = ["BAD_FRACTION", "CASES", "CASE_BY_KEY", "CENTRE", "Case", "H", "MAX_ABS_TOL", "NOTES",
           "SINGLE_MATERIAL", "UP", "Variant", "W", "bad_inputs", "degenerate_decals", "flat_material",
           "floor", "floor_points", "format_rows", "main", "make_decals", "make_lights", "opposite_pair",
           "run_case", "techniques_for", "translate", "write_table"]
