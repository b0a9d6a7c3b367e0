"""`decalbench scenes --fetch NAME|all`: the shared scenes, downloaded from their public sources
into the user's cache, where the catalog finds them by name like any other scene folder.

What to fetch is data: sources.toml beside this module (each scene's files, pinned URLs,
SHA-256 and attribution, as the scene READMEs record them), or the TOML file of the same form
that $DECALBENCH_SCENE_SOURCES names. $DECALBENCH_SCENE_URL_BASE fetches every file from
BASE/NAME/FILE instead of its recorded URL: a mirror, or a local server over a folder of scene
folders (``python -m http.server`` in ../shared/scenes serves exactly that layout); the recorded
SHA-256 still decides what is kept.

pooch does the downloading: into a temporary file in the scene's folder that is moved to its
name only once its hash matches, so a failed, cut-off or altered download leaves nothing a
later run could mistake for the scene; a file already there with the right hash is not fetched
again. A scene's mesh comes last, so its folder becomes a scene name only when complete.
"""
from __future__ import annotations

import logging
import os
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from harness import paths

from . import openctm
from .validation import SceneError

# What a converted file can be made with: (source, out, mesh name) -> (vertices, triangles).
CONVERSIONS = {"openctm": openctm.to_glb}
SOURCES = Path(__file__).with_name("sources.toml")
MESH_SUFFIXES = (".glb", ".gltf", ".obj")
# A dropped connection or a cut-off download is usually passing: tried again after 1 s, then 2 s
# (pooch's waits). A wrong hash or a 404 is tried again too, which costs those seconds.
RETRIES = 2
TIMEOUT_S = 30
_HEX64 = re.compile(r"[0-9a-f]{64}")


class FetchError(SceneError):
    """One scene that could not be fetched: one line naming it, the URL and what to do."""


@dataclass(frozen=True)
class SceneFile:
    name: str
    sha256: str
    url: str | None = None
    # A file made from a public one (`source`) by one of CONVERSIONS; when the bytes made here
    # differ from the recorded ones (another trimesh writes other JSON), the geometry must
    # still have the recorded vertex and triangle counts.
    source: str | None = None
    source_sha256: str | None = None
    convert: str | None = None
    vertices: int | None = None
    triangles: int | None = None


@dataclass(frozen=True)
class Source:
    name: str
    attribution: str
    files: tuple[SceneFile, ...]

    def ordered(self) -> list[SceneFile]:
        """The files, the mesh last (the catalog keys a scene folder on its mesh)."""
        return sorted(self.files, key=lambda f: Path(f.name).suffix.lower() in MESH_SUFFIXES)


def sources_file() -> Path:
    return Path(os.environ.get("DECALBENCH_SCENE_SOURCES") or SOURCES)


def _file(where: str, i: int, raw) -> SceneFile:
    at = f"{where}, file {i + 1}"
    if not isinstance(raw, dict):
        raise SceneError(f"{at}: a table of name, url and sha256 expected")
    name, sha = raw.get("name"), str(raw.get("sha256", "")).lower()
    # A name with a separator would write outside the scene's folder.
    if not isinstance(name, str) or not name or Path(name).name != name or name.startswith("."):
        raise SceneError(f"{at}: name {name!r} is not a plain file name")
    if not _HEX64.fullmatch(sha):
        raise SceneError(f"{at} ({name}): sha256 {raw.get('sha256')!r} is not 64 hex digits")
    unknown = set(raw) - {"name", "sha256", "url", "source", "source_sha256", "convert", "vertices", "triangles"}
    if unknown:
        raise SceneError(f"{at} ({name}): unknown key(s) {', '.join(sorted(unknown))}")
    if not isinstance(raw.get("url"), str) and not isinstance(raw.get("convert"), str):
        raise SceneError(f"{at} ({name}): neither a url to fetch it from nor the conversion that makes it")
    if "convert" in raw:
        if raw["convert"] not in CONVERSIONS:
            raise SceneError(f"{at} ({name}): convert = {raw['convert']!r}: not one of {', '.join(CONVERSIONS)}")
        src_sha = str(raw.get("source_sha256", "")).lower()
        if not isinstance(raw.get("source"), str) or not _HEX64.fullmatch(src_sha):
            raise SceneError(f"{at} ({name}): a converted file needs source (a URL) and source_sha256 (64 hex digits)")
        for k in ("vertices", "triangles"):
            if not isinstance(raw.get(k), int) or isinstance(raw.get(k), bool) or raw[k] < 1:
                raise SceneError(f"{at} ({name}): {k} = {raw.get(k)!r}: the converted mesh's count (a positive integer)")
        raw = {**raw, "source_sha256": src_sha}
    return SceneFile(name, sha, raw.get("url"), raw.get("source"), raw.get("source_sha256"), raw.get("convert"),
                     raw.get("vertices"), raw.get("triangles"))


def sources() -> dict[str, Source]:
    """{scene name: Source} of the sources file, checked (each problem one line naming it)."""
    path = sources_file()
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"scene sources {path}: {exc}") from None
    out = {}
    for name, raw in doc.items():
        where = f"scene sources {path}: [{name}]"
        if not isinstance(raw, dict) or not isinstance(raw.get("files"), list) or not raw["files"]:
            raise SceneError(f"{where}: needs [[{name}.files]] tables")
        if name == "all" or Path(name).name != name or name.startswith("."):
            raise SceneError(f"{where}: not usable as a scene folder's name")
        files = tuple(_file(where, i, f) for i, f in enumerate(raw["files"]))
        if not any(Path(f.name).suffix.lower() in MESH_SUFFIXES for f in files):
            raise SceneError(f"{where}: no {'/'.join(MESH_SUFFIXES)} file among its files")
        out[name] = Source(name, str(raw.get("attribution", "")), files)
    return out


def url_of(src: Source, f: SceneFile) -> str:
    """Where the file (or, for a converted one, its source) is downloaded from."""
    base = os.environ.get("DECALBENCH_SCENE_URL_BASE")
    url = f.url or f.source
    return f"{base.rstrip('/')}/{src.name}/{url.rsplit('/', 1)[-1]}" if base else url


def source_name(f: SceneFile) -> str:
    """The downloaded file's name in the scene's folder: the file itself, or its source."""
    return f.source.rsplit("/", 1)[-1] if f.convert else f.name


def _convert(src: Source, f: SceneFile, folder: Path) -> str:
    """Makes f from its downloaded source: moved into place only when its SHA-256 is the
    recorded one, or (bytes written by another library version) its counts are; '' or a note."""
    made = folder / f".{f.name}.converting"
    try:
        try:
            nv, nt = CONVERSIONS[f.convert](folder / source_name(f), made, Path(f.name).stem)
        except SceneError as exc:  # the decoder library missing, or a source it cannot read
            raise FetchError(f"{src.name}: {exc}") from None
        sha = _sha256(made)
        if sha != f.sha256 and (nv, nt) != (f.vertices, f.triangles):
            raise FetchError(f"{src.name}: converting {source_name(f)} gave {nv} vertices and {nt} triangles, not the "
                             f"recorded {f.vertices} and {f.triangles}; nothing was kept: report it")
        made.replace(folder / f.name)
    finally:
        made.unlink(missing_ok=True)
    return "" if sha == f.sha256 else (f" ({f.name}: not byte-identical to the recorded file, as another trimesh "
                                       f"writes it, but the same {nv} vertices and {nt} triangles)")


def _sha256(path: Path) -> str:
    from pooch import file_hash
    return file_hash(str(path), alg="sha256")


def _found_elsewhere(src: Source) -> Path | None:
    """The scene's mesh in a scene folder other than the fetched one (../shared/scenes),
    byte for byte the recorded file: nothing to fetch then."""
    from .catalog import found_scenes
    mesh = src.ordered()[-1]
    path = found_scenes().get(src.name)
    if path is None or path.name != mesh.name or path.is_relative_to(paths.fetched_scene_dir()):
        return None
    return path if _sha256(path) == mesh.sha256 else None


def _reason(exc: BaseException) -> str:
    """The operating system's words for a failed connection ('Connection refused'), not the
    several nested exception reprs requests wraps them in."""
    m = re.search(r"\[Errno -?\d+\] ([^'\")\]]+)", str(exc))
    return m.group(1).strip().rstrip(".") if m else type(exc).__name__


def _failure(scene: str, url: str, exc: Exception, want: str) -> FetchError:
    import requests.exceptions as rx
    mirror = "or set DECALBENCH_SCENE_URL_BASE to a mirror holding NAME/FILE"
    if isinstance(exc, rx.HTTPError):
        r = exc.response
        what = f"HTTP {r.status_code} {r.reason}" if r is not None else str(exc)
        return FetchError(f"{scene}: {url}: {what}: the file is not there; if it moved, {mirror[3:]}")
    if isinstance(exc, rx.Timeout):
        return FetchError(f"{scene}: {url}: no answer within {TIMEOUT_S} s; try again later, {mirror}")
    if isinstance(exc, rx.ConnectionError):
        return FetchError(f"{scene}: {url}: cannot connect ({_reason(exc)}); check the network or proxy "
                          f"(HTTPS_PROXY), {mirror}")
    if isinstance(exc, (rx.ChunkedEncodingError, rx.ContentDecodingError)):
        return FetchError(f"{scene}: {url}: the download stopped before the end of the file (the connection "
                          f"closed); nothing was kept: run the same command again")
    if isinstance(exc, ValueError) and "hash" in str(exc).lower():
        got = re.search(r"got '?(?:sha256:)?([0-9a-f]{64})", str(exc))
        has = f"has SHA-256 {got.group(1)[:16]}..." if got else "does not have the recorded SHA-256"
        return FetchError(f"{scene}: {url}: the file {has}, not the recorded {want[:16]}...: the source changed "
                          f"or the download was altered; nothing was kept: report it, {mirror}")
    if isinstance(exc, rx.RequestException):
        return FetchError(f"{scene}: {url}: {type(exc).__name__}: {_reason(exc)}; {mirror[3:]}")
    raise exc


def fetch(src: Source, progress: bool = False) -> tuple[Path, str]:
    """(the scene's mesh file, what happened) after fetching what is not yet in the cache;
    FetchError (one line) when a file cannot be had."""
    import pooch
    import requests.exceptions
    here = _found_elsewhere(src)
    if here is not None:
        return here, f"already at {here} with the recorded SHA-256; nothing fetched"
    folder = paths.fetched_scene_dir() / src.name
    files = src.ordered()
    # A converted file with other bytes was checked by its counts when it was made.
    had = [f.name for f in files if (folder / f.name).is_file()
           and (f.convert or _sha256(folder / f.name) == f.sha256)]
    todo = [f for f in files if f.name not in had]
    notes = ""
    if todo:
        fetcher = pooch.create(path=folder, base_url="", retry_if_failed=RETRIES,
                               registry={source_name(f): f"sha256:{f.source_sha256 if f.convert else f.sha256}"
                                         for f in todo},
                               urls={source_name(f): url_of(src, f) for f in todo})
        log = pooch.get_logger()
        level = log.level
        log.setLevel(logging.WARNING)  # pooch says each download at INFO; this command says what it did
        try:
            for f in todo:
                url = url_of(src, f)
                try:
                    fetcher.fetch(source_name(f),
                                  downloader=pooch.HTTPDownloader(progressbar=progress, timeout=TIMEOUT_S))
                except (ValueError, requests.exceptions.RequestException) as exc:
                    raise _failure(src.name, url, exc, f.source_sha256 if f.convert else f.sha256) from None
                if f.convert:
                    notes += _convert(src, f, folder)
        finally:
            log.setLevel(level)
    mesh = folder / files[-1].name
    done = (f"fetched {', '.join(source_name(f) + (f' -> {f.name}' if f.convert else '') for f in todo)} into"
            if todo else "already fetched in")
    return mesh, f"{done} {folder} (SHA-256 checked){notes}"


def fetch_cli(names: list[str]) -> int:
    """`scenes --fetch`: each scene a line on stdout, or an error line on stderr; 2 when any
    asked-for scene is not there afterwards."""
    known = sources()
    wanted: list[str] = []
    for n in names:
        if n not in known and n != "all":
            raise SceneError(f"--fetch {n}: not a scene to fetch; these are: {', '.join(known)}, all")
        wanted += [k for k in (known if n == "all" else [n]) if k not in wanted]
    failed = 0
    for n in wanted:
        try:
            mesh, what = fetch(known[n], progress=sys.stderr.isatty())
        except FetchError as exc:
            print(f"decalbench scenes: error: {exc}", file=sys.stderr)
            failed += 1
            continue
        print(f"{n}: {what}; --scene {n} loads {mesh}")
        if known[n].attribution:
            print(f"  credit it as: {known[n].attribution}")
    return 2 if failed else 0


def fetch_hint(name: str) -> str:
    """For an unknown scene name: how to get it, where it is one that can be fetched."""
    try:
        return f"; `decalbench scenes --fetch {name}` downloads it" if name in sources() else ""
    except SceneError:
        return ""


def not_here_line() -> str | None:
    """The `decalbench scenes` listing's line on the fetchable scenes that are not names yet."""
    from .catalog import found_scenes
    try:
        missing = [n for n in sources() if n not in found_scenes()]
    except SceneError:
        return None  # a broken sources file is said by --fetch, not by the listing
    return f"(to fetch: {', '.join(missing)}; `decalbench scenes --fetch NAME|all`)" if missing else None
