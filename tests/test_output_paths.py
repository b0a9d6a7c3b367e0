"""Every output path is a regular file or absent: a device node, a FIFO, a socket or a directory
where a command would write is refused with one line naming the flag and the path, and is left
as it was (a rename over it would replace what is not ours)."""
import os
import socket
import stat
import subprocess
import sys

import pytest

from harness.files import FileError, atomic_write, check_output_path

from sweep_folders import cli_env


def _fifo(path):
    os.mkfifo(path)
    return "a FIFO (named pipe)"


def _char_device(path):
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 7))  # the numbers of /dev/full
    return "a character device"


def _socket(path):
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()
    return "a socket"


MAKERS = [_fifo, _socket] + ([_char_device] if os.geteuid() == 0 else [])


def _same_node(path, before):
    now = os.lstat(path)
    return (now.st_ino, now.st_mode, now.st_rdev) == (before.st_ino, before.st_mode, before.st_rdev)


@pytest.mark.parametrize("make", MAKERS, ids=lambda f: f.__name__.strip("_"))
@pytest.mark.parametrize("flag", ["--json", "--csv", "-o", "--heatmap"])
def test_an_output_flag_refuses_what_is_not_a_regular_file(tmp_path, make, flag):
    path = tmp_path / "out.png"
    kind = make(path)
    before = os.lstat(path)
    with pytest.raises(ValueError) as exc:
        check_output_path(path, flag)
    assert str(exc.value) == f"{flag} {path}: is {kind}, not a regular file: not written over; name a file to write"
    assert _same_node(path, before)


@pytest.mark.parametrize("make", MAKERS + [os.mkdir], ids=lambda f: f.__name__.strip("_"))
def test_the_atomic_write_never_renames_over_what_is_not_a_regular_file(tmp_path, make):
    path = tmp_path / "results.csv"
    make(path)
    before = os.lstat(path)
    with pytest.raises(FileError) as exc:
        atomic_write(path, "a,b\n")
    assert f"{path}: is a" in str(exc.value) and "not written over" in str(exc.value), exc.value
    assert _same_node(path, before)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]  # no temporary left
    atomic_write(tmp_path / "other.csv", "a,b\n")  # a regular file or nothing is written as before
    atomic_write(tmp_path / "other.csv", "c,d\n")
    assert (tmp_path / "other.csv").read_text() == "c,d\n"


def test_render_to_a_device_node_is_one_line_and_leaves_it(tmp_path):
    path = tmp_path / "out.png"
    kind = (_char_device if os.geteuid() == 0 else _fifo)(path)
    before = os.lstat(path)
    r = subprocess.run([sys.executable, "-m", "harness.entry", "render", "--decals", "3", "--resolution", "32x18",
                        "-o", str(path)], env=cli_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r
    assert r.stderr.strip() == f"decalbench render: error: -o {path}: is {kind}, not a regular file: not written " \
                               "over; name a file to write", r.stderr
    assert _same_node(path, before)
