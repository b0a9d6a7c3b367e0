"""`decalbench scenes --fetch`: scenes downloaded from their sources into the user's cache, hash
checked, become names; every way a download fails is one line naming the scene, the URL and
what to do, and leaves nothing half-written in the cache. Files are served from 127.0.0.1 only.
"""
import hashlib
import http.server
import socket
import threading

import pytest

from harness import paths
from harness.cli import main
from harness.scene import SceneError, fetch, load_scene, openctm
from harness.scene import catalog
from harness.scene.catalog import REPOSITORY, found_scenes, scene_dirs
from harness.scene.loader import resolve_scene_path

SHARED = REPOSITORY.parent / "shared" / "scenes"
SHARED_SCENE_DIR = catalog.shared_scene_dir  # before the fixture hides it


class _Server:
    """Files by URL path; a path in `cut` sends its Content-Length but half the body, then
    closes (the first `cut[path]` times it is asked for)."""

    def __init__(self, directory=None):
        self.files, self.cut, self.hits = {}, {}, []
        srv = self

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *a, **k):
                super().__init__(*a, directory=str(directory or REPOSITORY / "no-such-folder"), **k)

            def do_GET(self):
                srv.hits.append(self.path)
                body = srv.files.get(self.path)
                if body is None:
                    return super().do_GET() if directory else self.send_error(404)
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if srv.cut.get(self.path, 0) > 0:
                    srv.cut[self.path] -= 1
                    self.wfile.write(body[: len(body) // 2])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

            def log_message(self, *a):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.base = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = _Server()
    yield s
    s.close()


@pytest.fixture(autouse=True)
def _isolated(tmp_path, monkeypatch):
    """A cache of the test's own; no scene folder but the fetched one (the shared scenes would
    answer for zdm2 without a download); no retries (each costs a second), and any request that
    is not for 127.0.0.1 goes to a proxy nobody listens on, so no test reaches the internet."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("DECALBENCH_SCENES", raising=False)
    monkeypatch.setattr(catalog, "shared_scene_dir", lambda: None)
    for k in ("DECALBENCH_SCENE_SOURCES", "DECALBENCH_SCENE_URL_BASE", "DECALBENCH_SCENE_CACHE"):
        monkeypatch.delenv(k, raising=False)
    for k in ("HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy", "ALL_PROXY", "all_proxy"):
        monkeypatch.setenv(k, f"http://127.0.0.1:{_dead_port()}")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")
    monkeypatch.setenv("no_proxy", "127.0.0.1")
    monkeypatch.setattr(fetch, "RETRIES", 0)


def _dead_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _box_glb() -> bytes:
    import trimesh
    return trimesh.Scene(trimesh.creation.box(extents=(4, 1, 4))).export(file_type="glb")


def _sources(tmp_path, monkeypatch, server, mesh: bytes, recorded: bytes | None = None):
    """A sources file of one scene, 'tinyroom' (no shared scene has that name): a licence text
    and a GLB served by `server`; `recorded` is what its sha256 says the GLB is."""
    licence = b"tinyroom: a test box, CC0\n"
    server.files.update({"/t/LICENCE.txt": licence, "/t/tinyroom.glb": mesh})
    sha = lambda b: hashlib.sha256(b).hexdigest()  # noqa: E731
    path = tmp_path / "sources.toml"
    path.write_text(f'[tinyroom]\nattribution = "tinyroom by nobody, CC0"\n'
                    f'[[tinyroom.files]]\nname = "tinyroom.glb"\nurl = "{server.base}/t/tinyroom.glb"\n'
                    f'sha256 = "{sha(recorded or mesh)}"\n'
                    f'[[tinyroom.files]]\nname = "LICENCE.txt"\nurl = "{server.base}/t/LICENCE.txt"\n'
                    f'sha256 = "{sha(licence)}"\n')
    monkeypatch.setenv("DECALBENCH_SCENE_SOURCES", str(path))
    return paths.fetched_scene_dir() / "tinyroom"


def _cached_files() -> list[str]:
    root = paths.fetched_scene_dir()
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()) if root.is_dir() else []


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_fetched_scene_is_checked_cached_and_a_name(tmp_path, monkeypatch, server, capsys):
    glb = _box_glb()
    folder = _sources(tmp_path, monkeypatch, server, glb)
    assert main(["scenes", "--fetch", "tinyroom"]) == 0
    out = capsys.readouterr().out
    assert "tinyroom: fetched LICENCE.txt, tinyroom.glb into" in out and "credit it as: tinyroom by nobody" in out
    assert server.hits == ["/t/LICENCE.txt", "/t/tinyroom.glb"]  # the mesh last: the folder is a name only when complete
    assert (folder / "tinyroom.glb").read_bytes() == glb
    assert _cached_files() == ["tinyroom/LICENCE.txt", "tinyroom/tinyroom.glb"]
    # --scene tinyroom resolves to the cached file, and the listing names it
    assert resolve_scene_path("tinyroom") == folder / "tinyroom.glb"
    assert found_scenes()["tinyroom"] == folder / "tinyroom.glb"
    assert load_scene("tinyroom", width=64, height=36).geometry.num_triangles == 12
    assert main(["scenes"]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("tinyroom "))
    assert row.split()[1] == "12" and row.endswith(str(folder / "tinyroom.glb"))
    # cached: a second fetch asks the server for nothing
    assert main(["scenes", "--fetch", "all"]) == 0
    assert "tinyroom: already fetched in" in capsys.readouterr().out
    assert len(server.hits) == 2


def test_a_wrong_hash_keeps_nothing(tmp_path, monkeypatch, server, capsys):
    _sources(tmp_path, monkeypatch, server, mesh=b"not the recorded bytes", recorded=_box_glb())
    assert main(["scenes", "--fetch", "tinyroom"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"decalbench scenes: error: tinyroom: {server.base}/t/tinyroom.glb: the file has SHA-256 "
                           f"{hashlib.sha256(b'not the recorded bytes').hexdigest()[:16]}")
    assert "nothing was kept" in line and "DECALBENCH_SCENE_URL_BASE" in line
    assert _cached_files() == ["tinyroom/LICENCE.txt"]  # the checked licence stays, the altered mesh does not
    assert "tinyroom" not in found_scenes()


def test_a_cut_off_download_keeps_nothing_and_a_retry_recovers(tmp_path, monkeypatch, server, capsys):
    glb = _box_glb()
    _sources(tmp_path, monkeypatch, server, glb)
    server.cut["/t/tinyroom.glb"] = 5
    assert main(["scenes", "--fetch", "tinyroom"]) == 2
    line = _one_error_line(capsys)
    assert line == (f"decalbench scenes: error: tinyroom: {server.base}/t/tinyroom.glb: the download stopped before "
                    f"the end of the file (the connection closed); nothing was kept: run the same command again")
    assert _cached_files() == ["tinyroom/LICENCE.txt"]
    assert "tinyroom" not in found_scenes()
    # a passing drop: pooch's retry gets the whole file
    server.cut["/t/tinyroom.glb"] = 1
    monkeypatch.setattr(fetch, "RETRIES", 1)
    assert main(["scenes", "--fetch", "tinyroom"]) == 0
    assert server.hits[-2:] == ["/t/tinyroom.glb", "/t/tinyroom.glb"]
    assert (paths.fetched_scene_dir() / "tinyroom" / "tinyroom.glb").read_bytes() == glb


def test_a_missing_file_names_the_scene_and_the_url(monkeypatch, server, capsys):
    # the shipped sources, pointed at a server that has none of their files
    monkeypatch.setenv("DECALBENCH_SCENE_URL_BASE", server.base + "/mirror/")
    assert main(["scenes", "--fetch", "zdm2"]) == 2
    assert _one_error_line(capsys) == (
        f"decalbench scenes: error: zdm2: {server.base}/mirror/zdm2/zdm2.txt: HTTP 404 Not Found: the file is not "
        f"there; if it moved, set DECALBENCH_SCENE_URL_BASE to a mirror holding NAME/FILE")
    assert _cached_files() == []
    with pytest.raises(SceneError, match=r"scene = 'zdm2': .*`decalbench scenes --fetch zdm2` downloads it"):
        load_scene("zdm2")


def test_no_network_is_one_line_per_scene(monkeypatch, capsys):
    base = f"http://127.0.0.1:{_dead_port()}"
    monkeypatch.setenv("DECALBENCH_SCENE_URL_BASE", base)
    assert main(["scenes", "--fetch", "zdm2", "--fetch", "steelribs"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"decalbench scenes: error: {n}: {base}/{n}/{f}: cannot connect (Connection refused); check the "
                   f"network or proxy (HTTPS_PROXY), or set DECALBENCH_SCENE_URL_BASE to a mirror holding NAME/FILE"
                   for n, f in (("zdm2", "zdm2.txt"), ("steelribs", "steelribs.mtl"))]
    assert _cached_files() == []


def _ctm_sources(tmp_path, monkeypatch, server, counts=None, sha=None):
    """A sources file of one scene, 'tinyctm': a GLB made from an OpenCTM box served by `server`
    (as sponza.glb is made from sponza.ctm); the recorded SHA-256 and counts are the ones the
    conversion gives unless `sha`/`counts` say otherwise."""
    import trimesh
    box = trimesh.creation.box(extents=(4, 1, 4))
    openctm.write(tmp_path / "box.ctm", box.vertices, box.faces)
    expected = tmp_path / "expected.glb"
    nv, nt = openctm.to_glb(tmp_path / "box.ctm", expected, "tinyctm")
    nv, nt = counts or (nv, nt)
    ctm = (tmp_path / "box.ctm").read_bytes()
    server.files["/t/box.ctm"] = ctm
    path = tmp_path / "ctm-sources.toml"
    path.write_text(f'[tinyctm]\n[[tinyctm.files]]\nname = "tinyctm.glb"\n'
                    f'sha256 = "{sha or hashlib.sha256(expected.read_bytes()).hexdigest()}"\n'
                    f'source = "{server.base}/t/box.ctm"\nsource_sha256 = "{hashlib.sha256(ctm).hexdigest()}"\n'
                    f'convert = "openctm"\nvertices = {nv}\ntriangles = {nt}\n')
    monkeypatch.setenv("DECALBENCH_SCENE_SOURCES", str(path))
    return expected


def test_a_converted_scene_is_made_from_its_source_and_checked(tmp_path, monkeypatch, server, capsys):
    expected = _ctm_sources(tmp_path, monkeypatch, server)
    assert main(["scenes", "--fetch", "tinyctm"]) == 0
    out = capsys.readouterr().out
    assert "fetched box.ctm -> tinyctm.glb into" in out and "(SHA-256 checked)" in out and "not byte" not in out
    mesh = paths.fetched_scene_dir() / "tinyctm" / "tinyctm.glb"
    assert mesh.read_bytes() == expected.read_bytes()
    sc = load_scene("tinyctm")
    assert sc.geometry.num_triangles == 12  # the box: 6 faces of 2 triangles
    assert main(["scenes", "--fetch", "tinyctm"]) == 0 and "already fetched in" in capsys.readouterr().out


def test_other_bytes_with_the_recorded_counts_are_kept_and_said(tmp_path, monkeypatch, server, capsys):
    _ctm_sources(tmp_path, monkeypatch, server, sha="0" * 64)
    assert main(["scenes", "--fetch", "tinyctm"]) == 0
    assert "not byte-identical to the recorded file" in capsys.readouterr().out


def test_a_conversion_with_other_counts_keeps_no_mesh(tmp_path, monkeypatch, server, capsys):
    _ctm_sources(tmp_path, monkeypatch, server, counts=(7, 3), sha="0" * 64)
    assert main(["scenes", "--fetch", "tinyctm"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("decalbench scenes: error: tinyctm: converting box.ctm gave 24 vertices and 12 "
                           "triangles, not the recorded 7 and 3; nothing was kept")
    assert _cached_files() == ["tinyctm/box.ctm"]  # the checked source stays; no mesh, no temporary


def test_no_openctm_library_is_one_line_saying_what_to_install(tmp_path, monkeypatch, server, capsys):
    _ctm_sources(tmp_path, monkeypatch, server)
    monkeypatch.setattr(openctm.ctypes, "CDLL", lambda *a, **k: (_ for _ in ()).throw(OSError("gone")))
    assert main(["scenes", "--fetch", "tinyctm"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("decalbench scenes: error: tinyctm: decoding OpenCTM needs the OpenCTM library "
                           "(libopenctm.so.1), which is not installed: apt-get install libopenctm1")
    assert "tinyctm/tinyctm.glb" not in _cached_files()


def test_a_bad_name_or_sources_file_is_one_line(tmp_path, monkeypatch, capsys):
    assert main(["scenes", "--fetch", "zdm3"]) == 2
    assert _one_error_line(capsys) == ("decalbench scenes: error: --fetch zdm3: not a scene to fetch; these are: "
                                       "zdm2, steelribs, sponza, all")
    bad = tmp_path / "bad.toml"
    bad.write_text('[x]\n[[x.files]]\nname = "x.glb"\nurl = "http://127.0.0.1:1/x.glb"\nsha256 = "abc"\n')
    monkeypatch.setenv("DECALBENCH_SCENE_SOURCES", str(bad))
    assert main(["scenes", "--fetch", "x"]) == 2
    assert _one_error_line(capsys) == (f"decalbench scenes: error: scene sources {bad}: [x], file 1 (x.glb): "
                                       f"sha256 'abc' is not 64 hex digits")
    bad.write_text('[x]\n[[x.files]]\nname = "../x.glb"\nurl = "http://127.0.0.1:1/x.glb"\nsha256 = "' + "0" * 64 + '"\n')
    assert main(["scenes", "--fetch", "x"]) == 2
    assert "name '../x.glb' is not a plain file name" in _one_error_line(capsys)


def test_the_fetched_folder_comes_after_the_scene_folders(tmp_path, monkeypatch):
    (tmp_path / "mine").mkdir()
    monkeypatch.setenv("DECALBENCH_SCENES", str(tmp_path / "mine"))
    monkeypatch.setattr(catalog, "shared_scene_dir", lambda: tmp_path / "shared")
    assert scene_dirs() == [tmp_path / "mine", tmp_path / "shared", tmp_path / "xdg" / "decalbench" / "fetched-scenes"]


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared scenes are not beside the repository")
def test_the_recorded_sources_are_the_shared_files(monkeypatch, capsys):
    """The shipped sources' names and SHA-256 are those of the shared scene folders: served as a
    mirror, every fetchable scene comes back byte for byte."""
    mirror = _Server(directory=SHARED)
    try:
        monkeypatch.setenv("DECALBENCH_SCENE_URL_BASE", mirror.base)
        assert main(["scenes", "--fetch", "zdm2", "--fetch", "steelribs"]) == 0
    finally:
        mirror.close()
    for name in ("zdm2/zdm2.glb", "zdm2/zdm2.txt", "steelribs/steelribs.obj", "steelribs/steelribs.mtl"):
        assert (paths.fetched_scene_dir() / name).read_bytes() == (SHARED / name).read_bytes()
    # with the shared folder a scene folder again, its identical sponza needs no conversion
    monkeypatch.setattr(catalog, "shared_scene_dir", SHARED_SCENE_DIR)
    capsys.readouterr()
    assert main(["scenes", "--fetch", "sponza"]) == 0
    assert f"sponza: already at {SHARED / 'sponza' / 'sponza.glb'} with the recorded SHA-256" in capsys.readouterr().out
