"""`decalbench report FOLDER... --out SITE/`: a static site of results folders (collect.py reads
them, compare.py sets devices and commits of one spec side by side, site.py renders templates/)."""
from __future__ import annotations

import argparse
import time


def cmd_report(a) -> int:
    from harness.report.site import build
    t0 = time.perf_counter()
    done = build(a.folders, a.out)
    print(f"report: {done['runs']} run(s), {done['comparisons']} comparison(s), {done['pages']} page(s) in "
          f"{a.out} ({time.perf_counter() - t0:.1f} s); open {a.out.rstrip('/')}/index.html")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("report", help="a static site (plain files) of results folders: every run, its "
                                             "tables, claims, figures and provenance, and devices compared")
    p.add_argument("folders", nargs="+", metavar="FOLDER",
                   help="results folders: runs (table.md, dynamic.md or run.json) or folders holding them")
    p.add_argument("--out", default="out/site", help="the site's folder (default %(default)s)")
    p.set_defaults(fn=cmd_report)
    return p
