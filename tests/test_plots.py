"""The figures, from a table built here (no GPU): every plot kind (and refit-decay's figure) renders with readable
panels — a one-line title and the context in a caption, no legend over a data area or a title,
no legend entry for something not drawn, a unit on every axis label, plain numbers on log axes,
each technique in its one colour in every figure and no pass in a technique's colour — and
`decalbench plot` turns every unusable input into one line on stderr with exit code 2, changing
nothing in the input folder."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import to_hex

from harness import files, plots
from harness.cli import main
from harness.plots import layout, style

COUNTS = (10, 100, 1000, 10000)


def table(kind="decals") -> pd.DataFrame:
    """A results.csv-like table: two sizes (radii), four counts, two modes, a technique with
    three parameter sets, per-pass rows with p5/p95, counters and errors."""
    rows = []
    if kind == "decals":
        techs = [("brute-force", "", ("ordered", "layered-wboit")), ("deferred-decals", "", ("ordered",)),
                 ("clustered", '{"capacity": 512}', ("ordered", "layered-wboit")),
                 *[("ray-query", json.dumps({"k": k}), ("ordered", "layered-wboit")) for k in (2, 4, 8)],
                 ("z-binning", "", ("ordered", "layered-wboit"))]
    else:
        techs = [("brute-force", "", ("paper", "windowed")), ("light-volumes", "", ("paper", "windowed")),
                 ("clustered", '{"capacity": 512}', ("paper", "windowed")), ("ray-query", "", ("paper", "windowed"))]
    for si, size in enumerate((0.25, 1.0)):
        for n in COUNTS:
            for ti, (tech, params, modes) in enumerate(techs):
                for mi, mode in enumerate(modes):
                    base = {"point_id": f"{tech}{params}{mode}{size}{n}", "scene": "floor", "resolution": "320x180",
                            "width": 320, "height": 180, "layers": 1, "rotation_deg": np.nan, "seed": 0,
                            "light_height": 0.1, "tau": 5 / 256, "device": "test GPU", "status": "ok",
                            "count": 6, "rounds": 2}
                    if kind == "decals":
                        base.update(decals=n, decal_size=size, lights=0, light_intensity=0.05, decal_technique=tech,
                                    blend=mode, light_technique="none", falloff="windowed", decal_params=params)
                    else:  # intensity 0.01 / 0.05 at tau 5/256: radii 0.7155..., 1.6 (as the paper's sweep)
                        base.update(decals=0, lights=n, light_intensity=(0.01, 0.05)[si], decal_technique="none",
                                    blend="ordered", light_technique=tech, falloff=mode, light_params=params)
                    total = 2.0 + (0.05 if tech == "brute-force" else 0.002 * (ti + 1)) * n * (1 + si)
                    overlaps = 50 * n * (1 + si)
                    counters = {f"{kind[:-1]}_overlaps": overlaps,
                                f"{kind[:-1]}_candidates": overlaps * (1 + (300 if tech == "brute-force" else ti))}
                    err = 0.0 if tech == "brute-force" and mi == 0 else 1e-4 * (ti + 1) + 3e-3 * mi
                    passes = [("frame/gbuffer", 0.2), (f"frame/{kind}/build", 0.1), ("frame/shading", 0.7),
                              ("frame/total", 1.0), ("host/update", 0.05)]
                    for ps, frac in passes:
                        m = total * frac
                        rows.append({**base, "pass": ps, "median": m, "p5": 0.8 * m, "p95": 1.3 * m, "mean": m,
                                     "rmse": err / 2, "rmse_vs_exact": err, **counters})
    return pd.DataFrame(rows)


def all_figures(kind):
    df = plots.prepare(table(kind))
    count, size = ("decals", "decal_size") if kind == "decals" else ("lights", "light_radius")
    return {"vs-count": plots.plot_vs(df, count), "vs-size": plots.plot_vs(df, size),
            "candidates": plots.plot_candidates(df), "breakdown": plots.plot_breakdown(df),
            "speed-vs-error": plots.plot_speed_vs_error(df)}


@pytest.fixture(scope="module")
def figures():
    figs = {f"{k}/{name}": f for k in ("decals", "lights") for name, f in all_figures(k).items()}
    for f in figs.values():
        f.canvas.draw()
    yield figs
    layout.plt().close("all")


def decay_run(frames=60, every=20):
    """refit-decay's rows, counts and run.json record for a short made-up run: a rebuild and two
    refit variants whose shading time grows, counted every `every` frames."""
    labels = ("rebuild", "refit only", "refit, rebuild every 20")
    rows = [{"frame": f, "update": u, "rebuild_every": (0, 0, 20)[i], "pass": ps,
             "ms": {"structure": 0.3, "shading": 10.0 + i * f / 10, "total": 12.0 + i * f / 10, "host": 0.1}[ps]}
            for i, u in enumerate(labels) for f in range(1, frames + 1)
            for ps in ("structure", "shading", "total", "host")]
    # the ratio moves by thousandths, as a real run's does (tick labels of three digits would repeat)
    counts = [{"frame": f, "update": u, "candidates": 1600 + f // every, "overlaps": 1000,
               "candidates_per_overlap": (1600 + f // every) / 1000}
              for u in labels for f in range(every, frames + 1, every)]
    info = {"device": "test GPU", "kind": "lights", "frames": frames, "rebuild_every": [0, 20], "params": {},
            "spec": {"scene": "floor", "lights": 1000, "width": 160, "height": 90, "moving": 1.0, "travel": 40.0,
                     "spawn_per_frame": 0}}
    return rows, counts, info


@pytest.fixture(scope="module")
def every_figure(figures):
    """The sweep figures and refit-decay's, which keeps the same conventions."""
    from harness import refit_decay
    fig = refit_decay.plot(*decay_run()[:2], None, decay_run()[2])
    fig.canvas.draw()
    yield {**figures, "refit-decay": fig}
    layout.plt().close(fig)


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_no_legend_over_data_or_titles(every_figure):
    for name, fig in every_figure.items():
        r = fig.canvas.get_renderer()
        axes = [a for a in fig.axes if a.get_visible()]
        assert all(a.get_legend() is None for a in axes), f"{name}: a legend inside a panel"
        assert len(fig.legends) == 1, name
        box = fig.legends[0].get_window_extent(r)
        assert 1 <= len(fig.legends[0].get_texts()) <= 12, name
        for ax in axes:
            assert not _overlaps(box, ax.get_window_extent(r)), f"{name}: legend over a panel"
            if ax.get_title():
                assert not _overlaps(box, ax.title.get_window_extent(r)), f"{name}: legend over a title"
        assert not _overlaps(box, fig._suptitle.get_window_extent(r)), name
        # nothing drawn outside the figure: legend and title inside its bounds
        full = fig.bbox
        for b in (box, fig._suptitle.get_window_extent(r)):
            assert b.x0 >= full.x0 - 1 and b.x1 <= full.x1 + 1 and b.y0 >= full.y0 - 1 and b.y1 <= full.y1 + 1, name


UNIT = re.compile(r"\((?:[^()]*)\)\s*$")
PLAIN = re.compile(r"^(0|-?\d+(\.\d+)?[kM]?|\de-\d+)$")


def shown(ax, which):
    """The tick labels drawn inside the axis' limits."""
    axis, (lo, hi) = (ax.xaxis, ax.get_xlim()) if which == "x" else (ax.yaxis, ax.get_ylim())
    return [t.label1.get_text() for t in axis.get_major_ticks()
            if t.label1.get_visible() and t.label1.get_text() and min(lo, hi) <= t.get_loc() <= max(lo, hi)]


def test_axis_labels_have_units_and_log_ticks_are_plain(every_figure):
    for name, fig in every_figure.items():
        axes = [a for a in fig.axes if a.get_visible()]
        for ax in axes:
            ss = ax.get_subplotspec()
            if ss.is_first_col():
                assert UNIT.search(ax.get_ylabel()), f"{name}: y label {ax.get_ylabel()!r} has no unit"
            if ss.is_last_row() or ax.get_xlabel():
                assert UNIT.search(ax.get_xlabel()), f"{name}: x label {ax.get_xlabel()!r} has no unit"
            outer = {"x": bool(ax.get_xlabel()), "y": ss.is_first_col()}  # inner panels share these ticks
            for which, axis, scale in (("x", ax.xaxis, ax.get_xscale()), ("y", ax.yaxis, ax.get_yscale())):
                labels = shown(ax, which)
                assert all("$" not in t and "×" not in t for t in labels), (name, labels)
                assert len(set(labels)) == len(labels), f"{name}: {which} tick labels repeat: {labels}"
                if scale == "log" and outer[which]:
                    assert labels and all(PLAIN.match(t.replace("−", "-")) for t in labels), (name, labels)
    # the time axis of the count figure is log and labelled 10, 100, 1k...
    labels = set(shown(every_figure["decals/vs-count"].axes[0], "x"))
    assert {"10", "100", "1k", "10k"} <= labels


def _technique_colours(fig):
    out = {}
    for text, h in zip(fig.legends[0].get_texts(), fig.legends[0].legend_handles):
        if text.get_text() in style.TECHNIQUES:
            out[text.get_text()] = to_hex(h.get_color())
    for ax in fig.axes:
        for c in ax.containers:  # error-bar markers (breakdown, speed vs error)
            tech = str(c.get_label()).split(" ")[0]
            if tech in style.TECHNIQUES and c.lines[0] is not None:
                out.setdefault(tech, to_hex(c.lines[0].get_color()))
                assert out[tech] == to_hex(c.lines[0].get_color()), c.get_label()
        for ln in ax.get_lines():
            tech = ln.get_label().split(" ")[0]
            if tech in style.TECHNIQUES:
                assert to_hex(ln.get_color()) == to_hex(style.TECHNIQUES[tech][0]), ln.get_label()
    return out


def test_each_technique_has_one_colour_everywhere(figures):
    seen = {}
    for name, fig in figures.items():
        cols = _technique_colours(fig)
        assert cols, f"{name}: no technique drawn with a colour"
        assert len(set(cols.values())) == len(cols), f"{name}: two techniques share a colour: {cols}"
        for tech, c in cols.items():
            assert seen.setdefault(tech, c) == c, (name, tech)
    assert {"brute-force", "clustered", "ray-query", "light-volumes", "deferred-decals"} <= set(seen)
    assert len(set(c for c, _ in style.TECHNIQUES.values())) == len(style.TECHNIQUES)


def test_print_widths_spread_and_rounded_values(figures):
    for name, fig in figures.items():
        assert fig.get_figwidth() in (style.SINGLE_IN, style.DOUBLE_IN), name
    # small multiples: a panel per size, one per mode; bands p5-p95 on every line
    fig = figures["decals/vs-count"]
    titles = [a.get_title() for a in fig.axes if a.get_visible()]
    assert len(titles) == 4 and "size 0.25 · ordered" in titles
    assert all(len(a.collections) == len(a.get_lines()) for a in fig.axes if a.get_visible())
    # the radius is printed as the spec rounds it, never 0.715542
    titles = " ".join(a.get_title() for a in figures["lights/vs-count"].axes)
    assert "radius 0.716" in titles and "0.7155" not in titles
    # the breakdown has a whisker per bar and nothing above the top of its panel
    ax = figures["decals/breakdown"].axes[0]
    tops = [p.get_y() + p.get_height() for p in ax.patches]
    whisk = [seg[:, 1].max() for c in ax.collections for seg in c.get_segments()]
    assert whisk and max(tops + whisk) <= ax.get_ylim()[1]
    # speed vs error: a step line for the Pareto front in each panel, with its legend entry
    fig = figures["decals/speed-vs-error"]
    assert "Pareto front" in [t.get_text() for t in fig.legends[0].get_texts()]
    for ax in (a for a in fig.axes if a.get_visible()):
        assert any(len(ln.get_xdata()) >= 1 and ln.get_drawstyle().startswith("steps") for ln in ax.get_lines())
    # the fixed settings are in the caption: scene, resolution, device, the other kind
    caption = " ".join(layout.caption_text(figures["decals/vs-count"]).split())
    for w in ("floor", "320x180", "test GPU", "no lights", "p5–p95"):
        assert w in caption, (w, caption)
    assert "frame/total" not in caption


def test_titles_are_one_line_and_the_context_is_a_caption_under_the_legend(every_figure):
    for name, fig in every_figure.items():
        r = fig.canvas.get_renderer()
        title, caption = fig._suptitle, [t for t in fig.texts if t.get_gid() == layout.CAPTION_GID]
        assert "\n" not in title.get_text() and title.get_window_extent(r).width <= fig.bbox.width, \
            (name, title.get_text())
        assert len(caption) == 1 and "test GPU" in " ".join(caption[0].get_text().split()), name  # the shared settings
        cap, legend = caption[0].get_window_extent(r), fig.legends[0].get_window_extent(r)
        assert cap.y1 <= legend.y0 + 1 and cap.y0 >= fig.bbox.y0 - 1 and cap.width <= fig.bbox.width, name
        for ax in (a for a in fig.axes if a.get_visible()):
            assert ax.get_tightbbox(r).y0 >= legend.y1 - 1, f"{name}: the legend runs into a panel"


def _drawn(fig):
    """What the panels draw: bar patches of some height, lines with points, collections."""
    out = []
    for ax in (a for a in fig.axes if a.get_visible()):
        out += [p for p in ax.patches if p.get_height() > 0]
        out += [ln for ln in ax.get_lines() if len(ln.get_xdata())]
        out += list(ax.collections)
    return out


def _shows(handle, artist) -> bool:
    """The legend handle stands for this drawn artist: a bar of its colour, a line of its colour
    (a technique), of its fill (a variant) or of its line style (a mode), whiskers of its colour."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle
    if isinstance(handle, Patch):
        return isinstance(artist, Rectangle) and to_hex(artist.get_facecolor()) == to_hex(handle.get_facecolor())
    if isinstance(artist, LineCollection):
        return len(artist.get_segments()) > 0 and to_hex(artist.get_color()[0]) == to_hex(handle.get_color())
    if not isinstance(artist, Line2D):
        return False
    if to_hex(handle.get_color()) != "#555555":  # a technique, the frame's marker or the Pareto front
        return to_hex(artist.get_color()) == to_hex(handle.get_color())
    if handle.get_marker() not in ("None", None, ""):
        return artist.get_fillstyle() == handle.get_fillstyle() and artist.get_marker() not in ("None", None, "")
    return artist.get_linestyle() == handle.get_linestyle()


def test_every_legend_entry_stands_for_something_drawn(every_figure):
    df = table()
    # a pass measured at 0 ms everywhere (nothing to upload in a static frame) draws no bar
    zero = df[df["pass"] == "frame/gbuffer"].assign(**{"pass": "frame/upload", "median": 0.0, "p5": 0.0, "p95": 0.0})
    fig = plots.plot_breakdown(plots.prepare(pd.concat([df, zero], ignore_index=True)))
    for name, f in {**every_figure, "decals/breakdown with a 0 ms pass": fig}.items():
        drawn = _drawn(f)
        for h in f.legends[0].legend_handles:
            assert any(_shows(h, a) for a in drawn), f"{name}: legend entry {h.get_label()!r} draws nothing"
    assert "upload" not in [t.get_text() for t in fig.legends[0].get_texts()]
    layout.plt().close(fig)


def _lab(colour):
    """CIELAB (D65) of an sRGB colour, for CIE76 distances."""
    from matplotlib.colors import to_rgb
    c = np.array(to_rgb(colour))
    c = np.where(c > 0.04045, ((c + 0.055) / 1.055) ** 2.4, c / 12.92)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ c
    f = np.cbrt(xyz / [0.95047, 1.0, 1.08883])
    f = np.where(xyz / [0.95047, 1.0, 1.08883] > 0.008856, f, 7.787 * xyz / [0.95047, 1.0, 1.08883] + 16 / 116)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_no_pass_colour_passes_for_a_technique_and_bands_stay_light(figures):
    techs = {t: _lab(c) for t, (c, _) in style.TECHNIQUES.items()}
    for ps, colour in {**style.PASSES, **{f"fallback {i}": c for i, c in enumerate(style.PASS_FALLBACK)}}.items():
        tech, dist = min(((t, float(np.linalg.norm(_lab(colour) - lab))) for t, lab in techs.items()),
                         key=lambda td: td[1])
        assert dist >= style.PASS_APART, f"pass {ps} ({colour}) looks like {tech} (delta E {dist:.1f})"
    for name in ("decals/vs-count", "lights/vs-size"):
        bands = [c for ax in figures[name].axes for c in ax.collections]
        assert bands and all(c.get_facecolor()[0][3] <= 0.1 for c in bands), name


def test_make_plots_writes_png_and_pdf_and_nothing_else(tmp_path):
    table().to_csv(tmp_path / "results.csv", index=False)
    (tmp_path / "run.json").write_text("{}")
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    made = plots.make_plots(tmp_path)
    names = {p.name for p in made}
    assert {"time-vs-decals.png", "time-vs-decal-size.png", "candidates-vs-decals.png", "breakdown.png",
            "speed-vs-error.png"} <= names
    after = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert {k: after[k] for k in before} == before  # inputs untouched
    assert set(after) - set(before) == names | {Path(n).with_suffix(".pdf").name for n in names}
    from PIL import Image
    for p in made:
        img = Image.open(p)
        assert img.size[0] in (int(style.SINGLE_IN * style.DPI), int(style.DOUBLE_IN * style.DPI))
        # the caption travels with the files: where a figure is pasted without it, it is still there
        assert img.text["Title"] and "320x180" in img.text["Description"] and "\n" not in img.text["Description"], p
        assert b"/Subject" in p.with_suffix(".pdf").read_bytes(), p


def _one_line(capsys, argv, *words):
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2, (rc, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert str(w) in err, (w, err)
    return err


@pytest.fixture()
def sweep_dir(tmp_path):
    d = tmp_path / "sweep"
    d.mkdir()
    table().to_csv(d / "results.csv", index=False)
    return d


def _snapshot(d):
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(d.iterdir())}


def test_bad_out_is_one_line(capsys, sweep_dir, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    before = _snapshot(sweep_dir)
    _one_line(capsys, ["plot", sweep_dir, "--out", f], "--out", f, "is a file")
    _one_line(capsys, ["plot", sweep_dir, "--out", "/sys/decalbench-plots"], "--out", "/sys/decalbench-plots")
    assert _snapshot(sweep_dir) == before


@pytest.mark.parametrize("content,words", [
    (b"", ["empty"]),
    (b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0", ["binary"]),
    (b"point_id,scene,decal_technique\n", ["missing column", "pass", "median"]),
    (b"point_id,scene,decal_technique,pass,median\n", ["header only"]),
    (b"point_id,decals,pass\nabc,10,frame/total\n", ["median"]),
    (b"point_id,decal_technique,pass,median\nabc,x,frame/total,fast\n", ["median", "'fast'"]),
])
def test_unusable_tables_are_one_line(capsys, tmp_path, content, words):
    (tmp_path / "results.csv").write_bytes(content)
    _one_line(capsys, ["plot", tmp_path], "results.csv", *words)
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]  # no figure, no temporary file
    assert (tmp_path / "results.csv").read_bytes() == content


@pytest.mark.parametrize("at,words", [("decals=999", ["decals=999", "10, 100, 1000, 10000"]),
                                      ("decals=nan", ["decals=nan"]),
                                      ("decal_size=3", ["decal_size=3", "0.25, 1"]),
                                      ("decals=lots", ["'lots'"]), ("colour=red", ["'colour'"])])
def test_at_values_not_in_the_sweep_are_errors(capsys, sweep_dir, at, words):
    before = _snapshot(sweep_dir)
    _one_line(capsys, ["plot", sweep_dir, "--at", at], *words)
    assert _snapshot(sweep_dir) == before  # refused before any figure is written


def test_at_a_value_as_the_figures_print_it(sweep_dir, tmp_path):
    lights = tmp_path / "lights"
    lights.mkdir()
    table("lights").to_csv(lights / "results.csv", index=False)
    assert plots.make_plots(lights, at={"light_radius": 0.716, "lights": 100})
    assert plots.make_plots(sweep_dir, at={"decals": 100})


def test_read_only_input_folder_is_one_line_and_untouched(capsys, sweep_dir, monkeypatch):
    before = _snapshot(sweep_dir)
    real_replace = files.os.replace

    def refuse(src, dst):  # the folder refuses writes, also for root (who ignores mode bits)
        if Path(dst).parent == sweep_dir:
            raise PermissionError(13, "Permission denied")
        real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", refuse)
    sweep_dir.chmod(0o555)
    try:
        _one_line(capsys, ["plot", sweep_dir], sweep_dir, "--out")
        after = _snapshot(sweep_dir)
    finally:
        sweep_dir.chmod(0o755)
    assert after == before  # no figure, no temporary file, results.csv unchanged
    out = sweep_dir.parent / "figs"
    monkeypatch.setattr(files.os, "replace", real_replace)
    assert main(["plot", str(sweep_dir), "--out", str(out)]) == 0
    assert (out / "time-vs-decals.png").exists() and _snapshot(sweep_dir) == before


def test_refit_decay_report_only_redraws_its_figure_from_the_folder(capsys, tmp_path):
    rows, counts, info = decay_run()
    pd.DataFrame(rows).to_csv(tmp_path / "decay.csv", index=False)
    pd.DataFrame(counts).to_csv(tmp_path / "counts.csv", index=False)
    (tmp_path / "run.json").write_text(json.dumps(info))
    before = _snapshot(tmp_path)
    assert main(["refit-decay", "--report-only", "--out", str(tmp_path)]) == 0
    assert "refit only" in capsys.readouterr().out  # the summary, as after a run
    after = _snapshot(tmp_path)
    assert {k: after[k] for k in before} == before and set(after) - set(before) == {"decay.png", "decay.pdf"}
    from PIL import Image
    text = Image.open(tmp_path / "decay.png").text
    assert "\n" not in text["Title"] and "160x90" in text["Description"] and "test GPU" in text["Description"]
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line(capsys, ["refit-decay", "--report-only", "--out", empty], "decay.csv", "counts.csv", "run.json")
    assert not list(empty.iterdir())


def test_a_caption_counts_many_configurations_of_mixed_code_instead_of_naming_them():
    df = table()  # every configuration measured by two code versions (one per size)
    df["code_version"] = np.where(df["decal_size"] == 0.25, "a" * 12, "b" * 12)
    fig = plots.plot_vs(plots.prepare(df), "decals")
    caption = " ".join(layout.caption_text(fig).split())
    n = len(plots.mixed_code(plots.prepare(df)))
    assert n > layout.MIXED_NAMED and f"rows from different code in {n} configurations" in caption, caption
    assert "capacity" not in caption and "ray-query" not in caption  # no configuration named
    layout.plt().close(fig)


def test_speed_vs_error_shows_the_largest_count_that_has_an_error():
    """A partial run, or a reference skipped over its work limit, leaves the largest count without
    an error: the figure shows the largest count that has one instead of failing."""
    df = table("lights")
    df.loc[df["lights"] == COUNTS[-1], ["rmse", "rmse_vs_exact"]] = np.nan
    fig = plots.plot_speed_vs_error(plots.prepare(df))
    assert f"at {COUNTS[-2]} lights" in fig._suptitle.get_text()


def test_a_partial_run_breaks_down_the_largest_count_every_configuration_reached():
    """In a partial run the largest count holds only the configurations measured first; the
    breakdown compares them all at the largest count they all reached."""
    df = table("decals")
    first = df["decal_technique"] == "brute-force"
    partial = df[(df["decals"] < COUNTS[-1]) | first]
    title = plots.plot_breakdown(plots.prepare(partial))._suptitle.get_text()
    assert f"at {COUNTS[-2]} decals" in title, title
    pending = df.copy()  # a results table lists the points still to be measured as pending
    pending.loc[(pending["decals"] == COUNTS[-1]) & ~first, "status"] = "pending"
    title = plots.plot_breakdown(plots.prepare(pending))._suptitle.get_text()
    assert f"at {COUNTS[-2]} decals" in title, title
    skipped = df.copy()
    skipped.loc[(skipped["decals"] == COUNTS[-1]) & first, "status"] = "skipped"
    title = plots.plot_breakdown(plots.prepare(skipped))._suptitle.get_text()
    assert f"at {COUNTS[-1]} decals" in title, "a skipped point was reached: " + title
