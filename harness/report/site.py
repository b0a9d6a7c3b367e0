"""The results site: Jinja2 templates (templates/) rendered into plain files that open from
file:// or any web server. Figures are copied beside the pages, so the site holds everything it
shows and no page loads anything from the network."""
from __future__ import annotations

import shutil
from pathlib import Path

from jinja2 import Environment, PackageLoader, select_autoescape

from harness.files import atomic_write
from harness.report.collect import find_runs, gate_history
from harness.report.compare import comparisons

ASSETS = ("style.css", "sort.js")


def _env() -> Environment:
    env = Environment(loader=PackageLoader("harness.report", "templates"), autoescape=select_autoescape(["html"]),
                      trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = lambda v: f"{v:.3g}" if isinstance(v, (int, float)) and v == v else "—"
    return env


def _copy_figures(run, site: Path) -> list[dict]:
    out = []
    for i, (src, alt) in enumerate(run.figures):
        rel = Path("figures") / run.slug / f"{i:02d}-{src.parent.name}-{src.name}"
        (site / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, site / rel)
        png = src.with_suffix(".png")
        entry = {"src": rel.as_posix(), "alt": alt, "name": f"{src.parent.name}/{src.stem}", "png": None}
        if src.suffix == ".svg" and png.exists():  # the PNG beside its SVG, for readers who want pixels
            shutil.copyfile(png, site / rel.with_suffix(".png"))
            entry["png"] = rel.with_suffix(".png").as_posix()
        out.append(entry)
    return out


def build(folders, out) -> dict:
    """Write the site for the runs in `folders` into `out`; returns what it wrote (counts)."""
    site = Path(out)
    site.mkdir(parents=True, exist_ok=True)
    runs = find_runs(folders)
    if not runs:
        raise ValueError(f"{', '.join(map(str, folders))}: no results run found (a folder with table.md, "
                         "dynamic.md or run.json)")
    env = _env()
    comps = comparisons(runs)
    gate = gate_history(folders)
    for name in ASSETS:
        atomic_write(site / name, (Path(__file__).parent / "templates" / name).read_text())
    pages = {"index.html": env.get_template("index.html").render(runs=runs, comparisons=comps, gate=gate)}
    for r in runs:
        pages[f"run-{r.slug}.html"] = env.get_template("run.html").render(run=r, figures=_copy_figures(r, site))
    pages["compare.html"] = env.get_template("compare.html").render(comparisons=comps)
    for name, text in pages.items():
        atomic_write(site / name, text)
    return {"runs": len(runs), "comparisons": len(comps), "pages": len(pages)}
