"""`decalbench report`: the results site, loaded from disk in headless Chromium (Debian's chromium
and chromium-driver, which scripts/setup.sh installs). Every page of every site built here must
load without a console error, broken link or image, empty table, or a width past 1280 px; the
index and a run page are checked for their layout from element boxes, and a table for sorting.

Three sites: a committed run with an undecided claim, a partial run (points dropped from a copy
of a committed folder), and one spec measured on two devices (a copy whose device and times
were changed)."""
import csv
import json
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from harness.cli import main

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "results" / "paper" / "lavapipe"
LIGHTS = PAPER / "lights"
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WIDTH = 1280
SLOWER = 1.5  # the second device's times: this many times the first's
SVG = '<svg xmlns="http://www.w3.org/2000/svg" width="120" height="60"><rect width="120" height="60"/></svg>'


def _drop_points(folder: Path, keep: int) -> list[str]:
    """Leave only the first `keep` points' rounds in a sweep folder (samples and their records)."""
    done = [json.loads(line) for line in (folder / "done.jsonl").read_text().splitlines() if line.strip()]
    pids = list(dict.fromkeys(r["point_id"] for r in done))[:keep]
    (folder / "done.jsonl").write_text("".join(json.dumps(r) + "\n" for r in done if r["point_id"] in pids))
    with open(folder / "samples.csv") as f:
        rows = list(csv.reader(f))
    with open(folder / "samples.csv", "w", newline="") as f:
        csv.writer(f).writerows([rows[0]] + [r for r in rows[1:] if r[0] in pids])
    return pids


def _other_device(folder: Path, name: str):
    """The same spec's folder as if another device had measured it, SLOWER times slower."""
    run = json.loads((folder / "run.json").read_text())
    for rec in [run, *run.get("runs", [])]:
        rec["device"], rec["driver"] = name, f"{name} driver 1.0"
    (folder / "run.json").write_text(json.dumps(run, indent=1))
    with open(folder / "samples.csv") as f:
        rows = list(csv.reader(f))
    ms = rows[0].index("ms")
    for r in rows[1:]:
        r[ms] = repr(float(r[ms]) * SLOWER)
    with open(folder / "samples.csv", "w", newline="") as f:
        csv.writer(f).writerows(rows)


def _committed_run() -> dict:
    """What the committed lights folder's own records say the site must show."""
    run = json.loads((LIGHTS / "run.json").read_text())
    claim = json.loads((PAPER / "claims.json").read_text())["claims"][1]["statistics"][0]
    return {"commit": run["commit"].removesuffix("-dirty")[:12], "date": run["date"][:10],
            "tree": "modified" if run["commit"].endswith("-dirty") else "clean", "points": run["points"],
            "interval": f"[{claim['lo']:.2f}, {claim['hi']:.2f}]"}


def _build(folders, out: Path) -> Path:
    assert main(["report", *map(str, folders), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def sites(tmp_path_factory):
    root = tmp_path_factory.mktemp("sites")
    partial = root / "partial" / "lights"
    shutil.copytree(LIGHTS, partial)
    kept = _drop_points(partial, 5)
    (partial / "breakdown.svg").write_text(SVG)
    a, b = root / "dev-a" / "lights", root / "dev-b" / "lights"
    shutil.copytree(LIGHTS, a)
    shutil.copytree(LIGHTS, b)
    _other_device(b, "Other GPU")
    claims = json.loads((PAPER / "claims.json").read_text())
    (a / "claims.json").write_text(json.dumps(claims))
    claims["claims"][1]["verdict"] = "supported"  # the other device decides the undecided claim
    (b / "claims.json").write_text(json.dumps(claims))
    return {"undecided": _build([PAPER], root / "site-undecided"),
            "partial": _build([partial.parent], root / "site-partial"),
            "two-devices": _build([a.parent, b.parent], root / "site-two"),
            "kept": kept}


@pytest.fixture(scope="module")
def browser():
    if not CHROMEDRIVER.exists() or not shutil.which("chromium"):
        pytest.fail("headless Chromium is missing: apt-get install chromium chromium-driver (scripts/setup.sh "
                    "installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={WIDTH},900"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    yield driver
    driver.quit()


def _open(browser, page: Path):
    browser.get(page.as_uri())
    browser.get_log("browser")  # what earlier pages logged is theirs
    browser.refresh()
    return browser


def _check_page(browser, page: Path) -> dict:
    """Load a page and fail on what a reader would see broken; returns what the page holds."""
    _open(browser, page)
    errors = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, f"{page.name}: console errors {errors}"
    hrefs = browser.execute_script("return Array.from(document.querySelectorAll('a[href]'), a => a.href)")
    for href in hrefs:
        url = urlparse(href)
        assert url.scheme == "file", f"{page.name}: a link off the site: {href}"
        assert Path(unquote(url.path)).is_file(), f"{page.name}: broken link {href}"
    broken = browser.execute_script(
        "return Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).map(i => i.src)")
    assert not broken, f"{page.name}: images that do not load: {broken}"
    no_alt = browser.execute_script("return Array.from(document.images).filter(i => !i.alt.trim()).length")
    assert no_alt == 0, f"{page.name}: {no_alt} image(s) without alt text"
    empty = browser.execute_script(
        "return Array.from(document.querySelectorAll('table')).filter(t => t.tBodies.length === 0 "
        "|| t.tBodies[0].rows.length === 0).length")
    assert empty == 0, f"{page.name}: {empty} empty table(s)"
    width = browser.execute_script("return document.documentElement.scrollWidth")
    assert width <= WIDTH, f"{page.name}: {width} px wide at a {WIDTH} px window"
    assert browser.execute_script("return document.documentElement.lang") == "en"
    return {"text": browser.find_element("tag name", "body").text, "tables": browser.execute_script(
        "return document.querySelectorAll('table').length"), "images": len(browser.execute_script(
            "return Array.from(document.images, i => i.src)"))}


@pytest.mark.parametrize("name", ["undecided", "partial", "two-devices"])
def test_every_page_loads_whole(sites, browser, name):
    pages = sorted(sites[name].glob("*.html"))
    assert {"index.html", "compare.html"} <= {p.name for p in pages} and len(pages) >= 3
    for page in pages:
        _check_page(browser, page)


def _box(browser, selector: str) -> dict:
    return browser.execute_script(
        "const r = document.querySelector(arguments[0]).getBoundingClientRect();"
        "return {top: r.top, bottom: r.bottom, left: r.left, right: r.right, width: r.width};", selector)


def test_index_layout_and_what_it_lists(sites, browser):
    page = _check_page(browser, sites["undecided"] / "index.html")
    h1, table = _box(browser, "h1"), _box(browser, "table#runs")
    view = browser.execute_script("return document.documentElement.clientWidth")
    assert h1["bottom"] <= table["top"], "the runs table starts above the page's heading"
    assert 0 <= table["left"] and table["right"] <= view, (table, view)
    assert table["width"] > view / 2, "the runs table is squeezed into a column"
    scopes = browser.execute_script("return Array.from(document.querySelectorAll('#runs thead th'), t => t.scope)")
    assert scopes and set(scopes) == {"col"}
    text = page["text"]
    c = _committed_run()
    for words in ("llvmpipe", c["commit"], c["tree"], c["date"], f"complete: {c['points']} of {c['points']} points measured",
                  "3 frames × 2 rounds", "No results of the regression gate"):
        assert words in text, words


def test_run_page_layout_claims_and_figures(sites, browser):
    (run,) = [p for p in sites["undecided"].glob("run-*.html")]
    page = _check_page(browser, run)
    h1, first = _box(browser, "h1"), _box(browser, "table")
    view = browser.execute_script("return document.documentElement.clientWidth")
    assert h1["bottom"] <= first["top"]
    for sel in ("table.claims", "figure img"):
        box = _box(browser, sel)
        assert 0 <= box["left"] and box["right"] <= view and box["width"] > 0, (sel, box, view)
    # every figure of the run's folders, each with its caption as alt text
    assert page["images"] == len(list(PAPER.rglob("*.png")))
    claims = browser.execute_script(  # the first claims table: the built-in scene's, where claim 2 is undecided
        "return Array.from(document.querySelector('table.claims').tBodies[0].rows, r => r.textContent)")
    undecided = [c for c in claims if "its overhead grows with decal/light size" in c]
    assert undecided and all("undecided" in c for c in undecided), undecided
    assert any(_committed_run()["interval"] in c for c in undecided), "the claim's interval is not shown"
    assert "supported when every measured kind's 95% interval lies above 1" in page["text"]
    assert "report run 1" in page["text"] and f"tree {_committed_run()['tree']}" in page["text"]


def test_partial_run_says_how_much_was_measured(sites, browser):
    text = _check_page(browser, sites["partial"] / "index.html")["text"]
    assert f"partial: {len(sites['kept'])} of {_committed_run()['points']} points measured" in text, text


def test_an_svg_takes_its_pngs_place_with_the_png_linked(sites, browser):
    (run,) = sites["partial"].glob("run-*.html")
    _check_page(browser, run)
    figure = browser.execute_script(
        "const f = Array.from(document.querySelectorAll('figure')).find(f => f.querySelector('img').src.endsWith('.svg'));"
        "return f && {width: f.querySelector('img').naturalWidth, png: f.querySelector('a').href}")
    assert figure and figure["width"] == 120 and figure["png"].endswith("breakdown.png"), figure


def test_two_devices_compared_with_intervals(sites, browser):
    text = _check_page(browser, sites["two-devices"] / "index.html")["text"]
    assert "Other GPU" in text and "1 comparison(s)" in text
    _check_page(browser, sites["two-devices"] / "compare.html")
    changed = browser.execute_script(
        "return Array.from(document.querySelectorAll('table.verdicts tbody tr'), r => Array.from(r.cells, c => c.textContent))")
    assert ["its overhead grows with decal/light size", "Claims", "undecided", "supported", "yes"] in changed, changed
    assert [r[4] for r in changed] == ["no", "yes", "no", "no", "no"], changed  # the real level's two unchanged
    rows = browser.execute_script(
        "return Array.from(document.querySelectorAll('table.ratios tbody tr'), r => Array.from(r.cells, c => c.textContent))")
    assert len(rows) == _committed_run()["points"]
    ratios = [float(r[3]) for r in rows]
    assert all(abs(x - SLOWER) < 0.01 for x in ratios), ratios
    verdicts = {r[5] for r in rows}
    assert "slower" in verdicts and "faster" not in verdicts, verdicts
    # a point of two rounds is undecided, whatever its ratio: the claims' rule
    assert all(r[5] == "undecided" for r in rows if r[6].startswith("2 /"))


def test_clicking_a_header_sorts_its_column(sites, browser):
    _open(browser, sites["two-devices"] / "compare.html")
    script = ("return Array.from(document.querySelectorAll('table.ratios tbody tr'), "
              "r => parseFloat(r.cells[1].textContent))")
    before = browser.execute_script(script)
    head = browser.find_elements("css selector", "table.ratios thead th")[1]
    head.click()
    up = browser.execute_script(script)
    assert up == sorted(before) and up != before
    head.click()
    assert browser.execute_script(script) == sorted(before, reverse=True)
    assert head.get_attribute("aria-sort") == "descending"


@pytest.mark.parametrize("make, words", [(lambda d: d / "absent", "not a folder"),
                                         (lambda d: d, "no results run found")])
def test_a_folder_without_runs_is_one_line(tmp_path, capsys, make, words):
    assert main(["report", str(make(tmp_path)), "--out", str(tmp_path / "site")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
