"""What a results site shows, read from results folders only (nothing is measured or written here).

A run is a folder that a report command wrote (table.md or dynamic.md at its top, the sweep folders
of its experiments below) or a lone sweep folder (run.json). Each run keeps its own table, claims,
figures and the provenance its run.json and claims.json record."""
from __future__ import annotations

import html
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from markupsafe import Markup

REPORTS = ("table.md", "dynamic.md")
# The regression gate keeps only its baseline commit among the results, not a verdict per run.
GATE_BASELINE = Path("baselines") / "regress.json"


@dataclass
class Experiment:
    name: str
    folder: Path
    run: dict
    spec_id: str
    completeness: str
    protocol: str


@dataclass
class Run:
    folder: Path
    slug: str
    title: str
    blocks: list = field(default_factory=list)       # the report's Markdown, as (kind, content)
    experiments: list = field(default_factory=list)
    claims: list = field(default_factory=list)        # (title, [claim dict])
    figures: list = field(default_factory=list)       # (source path, alt text)
    provenance: list = field(default_factory=list)    # (what, value)

    @property
    def first(self) -> dict:
        return self.experiments[0].run if self.experiments else {}

    @property
    def device(self) -> str:
        r = self.first
        return f"{r.get('device', 'not recorded')} ({r.get('driver', 'driver not recorded')})"

    @property
    def commit(self) -> str:
        return str(self.first.get("commit", "")).removesuffix("-dirty") or "not recorded"

    @property
    def tree(self) -> str:
        """clean / modified / not recorded: a run records a changed tree as a -dirty commit, and the
        paper's claims.json says it per measuring run."""
        states = [bool(m.get("dirty")) for _, m in self.measured_by() if "dirty" in m]
        states += [str(e.run.get("commit", "")).endswith("-dirty") for e in self.experiments
                   if e.run.get("commit")]
        if not states:
            return "not recorded"
        return "modified" if any(states) else "clean"

    @property
    def date(self) -> str:
        return str(self.first.get("date", "not recorded"))

    def measured_by(self) -> list[tuple[int, dict]]:
        """The measuring runs of a report command (the paper's claims.json records them)."""
        doc = _json(self.folder / "claims.json") or {}
        return [(i, m) for i, m in enumerate(doc.get("protocol", {}).get("measured_by", [])) if isinstance(m, dict)]


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def inline(text: str) -> Markup:
    """The Markdown the reports use inside a line: **bold**, `code` and [text](link)."""
    t = html.escape(text, quote=False)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return Markup(t)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def parse_markdown(text: str) -> list[tuple[str, object]]:
    """The reports' Markdown as blocks: ("h", (level, text)), ("p", text), ("li", [items]),
    ("table", (header, rows)), ("img", (alt, path)). Only what the report writers emit."""
    blocks, para, items = [], [], []
    lines = text.splitlines()

    def flush():
        if para:
            blocks.append(("p", inline(" ".join(para))))
            para.clear()
        if items:
            blocks.append(("li", [inline(i) for i in items]))
            items.clear()

    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        if line.startswith("|"):
            flush()
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            body = [[inline(c) for c in r] for r in rows[2:] if len(rows) > 1]
            blocks.append(("table", ([inline(c) for c in rows[0]], body)))
            continue
        m = re.match(r"(#+)\s+(.*)", line)
        img = re.match(r"!\[([^\]]*)\]\(([^)]+)\)", line)
        if m:
            flush()
            blocks.append(("h", (len(m.group(1)), inline(m.group(2)))))
        elif img:
            flush()
            blocks.append(("img", (img.group(1), img.group(2))))
        elif line.startswith("- "):
            if para:
                flush()
            items.append(line[2:])
        elif not line.strip():
            flush()
        elif items:
            items[-1] += " " + line.strip()
        else:
            para.append(line.strip())
        i += 1
    flush()
    return blocks


def _spec_id(folder: Path, run: dict) -> str:
    """The sweep's identity (harness.sweep.shards.spec_hash): folders of one spec measured the same
    points under one protocol, whatever device or commit measured them."""
    from harness.sweep.merge import read_part
    try:
        return read_part(folder, folder).hash
    except Exception:  # noqa: BLE001 — a spec this code no longer loads still names itself
        spec = run.get("spec", {})
        return "name:" + json.dumps([spec.get("name"), spec.get("protocol")], sort_keys=True, default=str)


def _completeness(folder: Path) -> str:
    from harness.table_head import folder_completeness
    try:
        done = folder_completeness(folder)
    except Exception as exc:  # noqa: BLE001 — a damaged folder is shown as such, the site still builds
        return f"not readable: {exc}"
    return done.line() if done is not None else "no sweep state"


def protocol_text(spec: dict) -> str:
    p = spec.get("protocol", {}) if isinstance(spec, dict) else {}
    if not p:
        return "not recorded"
    text = f"{p.get('frames', '?')} frames × {p.get('rounds', '?')} rounds, warm-up {p.get('warmup', '?')} frame(s)"
    return text + (", error images" if p.get("error") else "") + (", counters" if p.get("counters") else "")


def experiment(folder: Path, name: str) -> Experiment:
    from harness.sweep.run_json import read_run_json
    try:
        run = read_run_json(folder / "run.json")
    except Exception:  # noqa: BLE001
        run = _json(folder / "run.json") or {}
    return Experiment(name, folder, run, _spec_id(folder, run), _completeness(folder),
                      protocol_text(run.get("spec", {})))


def caption(png: Path) -> str:
    """A figure's alt text: the caption harness.plots.layout.save writes into the PNG's metadata."""
    from PIL import Image
    try:
        with Image.open(png) as im:
            info = im.info
    except OSError:
        info = {}
    text = " ".join(str(info.get(k, "")) for k in ("Title", "Description")).strip()
    return text or f"figure {png.stem.replace('-', ' ')} of {png.parent.name}"


def _figures(folder: Path, blocks) -> list[tuple[Path, str]]:
    """Every figure of the run: those its report shows, in its order, then any other PNG; the SVG
    takes a PNG's place where both exist."""
    named = [folder / c[1] for k, c in blocks if k == "img"]
    found = sorted(p for p in folder.rglob("*.png") if p.is_file())
    out = []
    for png in dict.fromkeys([p for p in named if p.exists()] + found):
        svg = png.with_suffix(".svg")
        out.append((svg if svg.exists() else png, caption(png)))
    return out


def _claims(folder: Path) -> list:
    doc = _json(folder / "claims.json")
    if not isinstance(doc, dict):
        return []
    titles = {"claims": "Claims", "real_level_claims": "Claims on the real level"}
    return [(titles.get(k, k.replace("_", " ")), v) for k, v in doc.items()
            if isinstance(v, list) and all(isinstance(c, dict) and "verdict" in c for c in v) and v]


def _provenance(r: Run) -> list[tuple[str, str]]:
    out = []
    for e in r.experiments:
        run = e.run
        for key in ("device", "driver", "vulkan", "host", "commit", "date"):
            if run.get(key):
                out.append((f"{e.name}: {key}", str(run[key])))
        out.append((f"{e.name}: spec", f"{run.get('spec', {}).get('name', '?')} ({e.spec_id})"))
        for i, m in enumerate(run.get("runs", []) if isinstance(run.get("runs"), list) else []):
            if isinstance(m, dict):
                out.append((f"{e.name}: measuring run {i + 1}",
                            ", ".join(f"{k} {m[k]}" for k in ("date", "commit", "device", "host") if m.get(k))))
    for i, m in r.measured_by():
        changed = ", ".join(m.get("changed", [])) or "none"
        out.append((f"report run {i + 1}", f"{m.get('date', '?')}, commit {m.get('commit', '?')}, "
                    f"tree {'modified' if m.get('dirty') else 'clean'} (changed: {changed})"))
    return out


def _slug(folder: Path, taken: set) -> str:
    parts = [p for p in folder.resolve().parts[-3:] if p not in ("/", "results")]
    base = re.sub(r"[^a-z0-9]+", "-", "-".join(parts).lower()).strip("-") or "run"
    slug, n = base, 2
    while slug in taken:
        slug, n = f"{base}-{n}", n + 1
    taken.add(slug)
    return slug


def read_run(folder: Path, taken: set) -> Run:
    report = next((folder / n for n in REPORTS if (folder / n).exists()), None)
    subs = sorted(d for d in folder.iterdir() if d.is_dir() and (d / "run.json").exists())
    if (folder / "run.json").exists():
        exps = [experiment(folder, folder.name)]
    else:
        exps = [experiment(d, d.name) for d in subs]
    blocks = parse_markdown(report.read_text()) if report else []
    title = next((str(c[1]) for k, c in blocks if k == "h" and c[0] == 1), None)
    if title is None:
        title = exps[0].run.get("spec", {}).get("name", folder.name) if exps else folder.name
    r = Run(folder, _slug(folder, taken), Markup(title).striptags(), blocks, exps, _claims(folder))
    r.figures = _figures(folder, blocks)
    r.provenance = _provenance(r)
    return r


def is_run(folder: Path) -> bool:
    return any((folder / n).exists() for n in (*REPORTS, "run.json"))


def find_runs(folders) -> list[Run]:
    """The runs in (or below) the given folders, in the order given; a folder below a run is that
    run's experiment, not a run of its own."""
    seen, runs, taken = set(), [], set()

    def walk(f: Path):
        key = f.resolve()
        if key in seen:
            return
        seen.add(key)
        if is_run(f):
            runs.append(read_run(f, taken))
            return
        for d in sorted(p for p in f.iterdir() if p.is_dir()):
            walk(d)

    for f in folders:
        f = Path(f)
        if not f.is_dir():
            raise ValueError(f"{f}: not a folder (report takes results folders)")
        walk(f)
    return runs


def gate_history(folders) -> list[dict]:
    """The regression gate's records found in the folders: its baseline file, where one is given."""
    out = []
    for f in folders:
        for path in (Path(f) / GATE_BASELINE, Path(f) / GATE_BASELINE.name):
            doc = _json(path)
            if isinstance(doc, dict) and doc.get("commit"):
                out.append({"file": str(path), **{k: str(doc.get(k, "")) for k in ("commit", "subject", "date")}})
    return out
