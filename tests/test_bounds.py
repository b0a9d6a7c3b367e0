"""Bounds and messages: each value the suite cannot use is refused before any work with one line
that names the flag, file or field and the value (exit 2) — never a traceback, numpy's own
words, another flag's name or an internal field, and never a NaN render or a silent choice."""
import json
import time
import warnings

import pytest

from harness.cli import main
from harness.scene import SceneError, load_scene

from gltf_files import floor_document

R = ["render", "--resolution", "16x8", "--frames", "1"]


def _one_line(capsys, argv, rc=2):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (NaN positions) is a failure too
        got = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert got == rc, (got, err)
    assert err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("args, words", [
    (["--decals", "4", "--spawn-per-frame", "10"],
     ["--spawn-per-frame 10: more than the scene's 4 decals", "use at most 4"]),
    (["--decals", "4", "--spawn-per-frame", str(10 ** 23)],  # past int64
     [f"--spawn-per-frame {10 ** 23}: more than the scene's 4 decals"]),
    (["--decals", "4", "--spawn-per-frame", str(10 ** 23), "--motion", "gpu"],  # the other motion path
     [f"--spawn-per-frame {10 ** 23}: more than the scene's 4 decals"]),
    (["--decals", "4", "--spawn-per-frame", str(10 ** 21)],  # was an OverflowError traceback
     [f"--spawn-per-frame {10 ** 21}: more than"]),
    (["--decals", "4", "--moving", "1", "--travel", "1e300"],  # was NaN positions and RuntimeWarnings
     ["--travel 1e+300: a moving decal's circle (radius 2.5e+299)", "beyond +-1e+18", "use a smaller travel"]),
    (["--decals", "4", "--moving", "1", "--travel", "1e30"],  # rendered past the coordinate bound
     ["--travel 1e+30: a moving decal's circle", "beyond +-1e+18"]),
    (["--lights", "3", "--moving", "1", "--travel", "1e30"],
     ["--travel 1e+30: a moving light's circle", "beyond +-1e+18"]),
])
def test_motion_bounds_name_the_flag(capsys, tmp_path, args, words):
    err = _one_line(capsys, [*R, *args, "-o", tmp_path / "o.png"])
    assert err.startswith("decalbench render: error: "), err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "o.png").exists()


def test_motion_within_the_bounds_still_renders(capsys, tmp_path):
    assert main([*R, "--decals", "4", "--spawn-per-frame", "4", "--moving", "1", "--travel", "3",
                 "-o", str(tmp_path / "o.png")]) == 0
    assert (tmp_path / "o.png").stat().st_size > 0


@pytest.mark.parametrize("argv, flag", [
    (["paper", "--resolution", "0x0"], "--resolution '0x0'"),  # named paper.toml
    (["doctor", "--calibrate", "0x0"], "--calibrate '0x0'"),    # named --resolution
])
def test_a_resolution_flag_is_named_as_given(capsys, tmp_path, argv, flag):
    err = _one_line(capsys, [*argv, *(["--out", tmp_path / "p"] if argv[0] == "paper" else [])])
    assert f"{flag}: expected WIDTHxHEIGHT" in err and "paper.toml" not in err, err
    assert not (tmp_path / "p").exists()


def _gltf(path, nodes, **extra):
    path.write_text(json.dumps(floor_document(nodes, **extra)))
    return path


def test_a_gltf_decal_weight_past_the_bound_names_file_and_node(tmp_path):
    from test_gltf_authored import _write
    weight = "1" + "0" * 309  # 1e309: inf as a float
    with pytest.raises(SceneError) as e:
        load_scene(str(_write(tmp_path / "w.gltf", [{"name": f"DECAL.{weight}.1"}])))
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'w.gltf'}: node 1 (") and "weight = '100000000000...000000' (310 characters)" \
        in msg and "at most 1e+18" in msg and len(msg) < 300, msg


def test_a_gltf_far_plane_past_the_bound_names_file_and_camera(tmp_path):
    cams = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1, "zfar": 1e39}}]
    path = _gltf(tmp_path / "z.gltf", [{"mesh": 0}, {"name": "view", "camera": 0, "translation": [0, 2, 8]}],
                 cameras=cams)
    with pytest.raises(SceneError, match=r"z\.gltf: camera 'view' \(node 1, camera 0\): perspective\.zfar = 1e\+39: "
                                         r"beyond 4e\+18"):
        load_scene(str(path))


@pytest.mark.parametrize("toml, key", [
    ('base = "floor"\nseed = -5\n', "seed"),
    ('base = "floor"\n[decals]\ncount = 5\nseed = -5\n', "decals.seed"),
    ('base = "floor"\n[lights]\ncount = 5\nseed = -5\n', "lights.seed"),
])
def test_a_negative_toml_seed_is_named(tmp_path, toml, key):
    (tmp_path / "s.toml").write_text(toml)
    with pytest.raises(SceneError) as e:
        load_scene(str(tmp_path / "s.toml"))
    assert str(e.value) == f"{tmp_path / 's.toml'}: {key} = -5: must be >= 0", str(e.value)


def test_raycast_extents_below_the_bound_name_the_files_key(tmp_path):
    (tmp_path / "rc.toml").write_text('base = "floor"\n[decals]\nplacement = "raycast"\nextents = [1e-30, 0.3, 0.06]\n')
    with pytest.raises(SceneError) as e:
        load_scene(str(tmp_path / "rc.toml"))
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'rc.toml'}: decals.extents = [1e-30, 0.3, 0.06]: ") and \
        "at least 2e-06" in msg and "half_extents[" not in msg, msg


def test_plot_of_an_all_failed_sweep_says_so(capsys, tmp_path):
    (tmp_path / "results.csv").write_text(
        "point_id,scene,decals,decal_technique,light_technique,status,pass\n"
        "ab12,nosuch,1,brute-force,brute-force,\"failed: SceneError: scene = 'nosuch': not a builtin\",\n"
        "cd34,nosuch,2,brute-force,brute-force,\"failed: SceneError: scene = 'nosuch': not a builtin\",\n")
    err = _one_line(capsys, ["plot", tmp_path])
    assert "results.csv: nothing to plot: none of its 2 point(s) was measured (2 failed; first: point ab12: failed: " \
           "SceneError: scene = 'nosuch'" in err and "missing column" not in err, err


def test_plot_at_given_twice_is_refused(capsys, tmp_path):
    from test_plots import table
    table().to_csv(tmp_path / "results.csv", index=False)
    for at in (["--at", "decals=10", "--at", "decals=100"], ["--at", "decals=10", "decals=100"]):
        err = _one_line(capsys, ["plot", tmp_path, *at])
        assert "--at 'decals=100': decals is given twice (decals=10 and decals=100)" in err, err
    assert [p.name for p in tmp_path.iterdir()] == ["results.csv"]  # refused before any figure


@pytest.mark.parametrize("camera, far", [("0,5,500:0,0,0", "200"), ("0,2,-400:0,0,-500", "200")])
def test_a_camera_beyond_its_far_plane_is_told_so(capsys, tmp_path, camera, far):
    err = _one_line(capsys, [*R, "--decals", "3", "--camera", camera, "-o", tmp_path / "o.png"])
    assert f"--camera '{camera}': the camera is " in err and f"beyond its far plane at {far}" in err and \
        "give the scene a camera" not in err, err


def test_a_camera_that_looks_away_is_told_to_point_at_the_scene(capsys, tmp_path):
    err = _one_line(capsys, [*R, "--decals", "3", "--camera", "0,5,10:0,10,10", "-o", tmp_path / "o.png"])
    assert err.endswith("--camera '0,5,10:0,10,10': the camera sees no surface (an empty view): point it at the scene")


@pytest.mark.parametrize("what", ["file", "missing"])
def test_decalbench_scenes_that_is_not_a_folder_is_named(capsys, monkeypatch, tmp_path, what):
    p = tmp_path / "scenes"
    if what == "file":
        p.write_text("")
    monkeypatch.setenv("DECALBENCH_SCENES", str(p))
    err = _one_line(capsys, ["scenes"])
    assert err == (f"decalbench scenes: error: DECALBENCH_SCENES = '{p}': {p}: "
                   f"{'is a file' if what == 'file' else 'no such folder'}, not a folder of scenes; set it to folders "
                   "of scenes separated by ':', or unset it"), err


def test_one_broken_gltf_does_not_hide_the_other_scenes(capsys, monkeypatch, tmp_path):
    (tmp_path / "good").mkdir()
    _gltf(tmp_path / "good" / "good.gltf", [{"mesh": 0}])
    (tmp_path / "broken.gltf").write_text('{"asset": {"version": "2.0"}, "nodes": 5}')
    monkeypatch.setenv("DECALBENCH_SCENES", str(tmp_path))
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines()}
    assert rows["good"].split()[1] == "2" and "floor" in rows
    assert rows["broken"].split()[1] == "?" and "broken.gltf (cannot be read: nodes = 5: must be a list)" in rows["broken"]


def test_many_cameras_of_one_name_are_named_in_linear_time():
    from harness.scene.gltf_cameras import camera_names
    n = 20_000
    doc = {"nodes": [{"name": "cam", "camera": 0}] * n, "cameras": [{"type": "perspective"}]}
    t0 = time.perf_counter()
    names = camera_names(doc, [(i, 0) for i in range(n)])
    took = time.perf_counter() - t0
    assert names[:3] == ["cam", "cam.1", "cam.2"] and names[-1] == f"cam.{n - 1}" and len(set(names)) == n
    assert took < 1.0, took  # a search from .1 for each camera took minutes here
    # a name that is itself a suffixed one is kept apart
    assert camera_names({"nodes": [{"name": "a"}, {"name": "a.1"}, {"name": "a"}], "cameras": [{}]},
                        [(0, 0), (1, 0), (2, 0)]) == ["a", "a.1", "a.2"]
