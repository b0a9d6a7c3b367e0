"""scripts/setup.sh's checks, run alone (SETUP_CHECK_ONLY=1) with the machine's probed values
given: which Vulkan driver it settles on, when it stops, and what it names as missing. Nothing
is installed."""
import os
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "setup.sh"
ALL = "libvulkan1 glslang-tools vulkan-validationlayers python3-venv vulkan-tools spirv-tools libopenctm1 chromium chromium-driver mesa-vulkan-drivers"


def check(tmp_path, manifests=("lvp_icd.x86_64.json",), render_node=False, **env):
    icd = tmp_path / "icd.d"
    icd.mkdir(exist_ok=True)
    for m in manifests:
        (icd / m).write_text("{}")
    dri = tmp_path / "dri"
    dri.mkdir(exist_ok=True)
    if render_node:
        (dri / "renderD128").touch()
    base = {"PATH": os.environ["PATH"], "SETUP_CHECK_ONLY": "1", "SETUP_ICD_DIRS": str(icd),
            "SETUP_DRI_DIR": str(dri), "SETUP_OS_ID": "ubuntu", "SETUP_OS_VERSION": "22.04",
            "SETUP_OS_CODENAME": "jammy", "SETUP_MESA_VERSION": "23.2.1-1ubuntu3.1~22.04.2",
            "SETUP_MESA_CANDIDATE": "23.2.1-1ubuntu3.1~22.04.2", "SETUP_CAN_APT": "0", "SETUP_INSTALLED": ALL}
    res = subprocess.run(["bash", str(SCRIPT)], env=base | env, capture_output=True, text=True, timeout=30)
    return res.returncode, res.stdout, res.stderr


def test_a_vendor_driver_goes_on_with_an_old_mesa(tmp_path):
    rc, out, err = check(tmp_path, manifests=("lvp_icd.x86_64.json", "nvidia_icd.json"))
    assert rc == 0, err
    assert "GPU driver of nvidia_icd.json" in out


def test_without_a_gpu_driver_an_old_mesa_stops_in_one_line(tmp_path):
    # Mesa's own GPU manifests are on every machine with Mesa: without a render node they are no GPU.
    rc, out, err = check(tmp_path, manifests=("lvp_icd.x86_64.json", "radeon_icd.x86_64.json", "intel_icd.x86_64.json",
                                              "gfxstream_vk_icd.x86_64.json"))
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "mesa-vulkan-drivers >= 25" in lines[0] and "ray_query" in lines[0], err


def test_a_mesa_gpu_driver_counts_where_there_is_a_gpu(tmp_path):
    rc, out, err = check(tmp_path, manifests=("lvp_icd.x86_64.json", "radeon_icd.x86_64.json"), render_node=True)
    assert rc == 0, err
    assert "GPU driver of radeon_icd.x86_64.json" in out


def test_lavapipe_asked_for_needs_mesa_25_despite_a_gpu(tmp_path):
    rc, _, err = check(tmp_path, manifests=("nvidia_icd.json",), DECALBENCH_LAVAPIPE="1")
    assert rc == 1 and "mesa-vulkan-drivers >= 25" in err
    rc, out, err = check(tmp_path, manifests=("nvidia_icd.json",), DECALBENCH_LAVAPIPE="1", SETUP_MESA_VERSION="25.0.7-2")
    assert rc == 0, err
    assert "lavapipe of Mesa 25.0.7" in out


@pytest.mark.parametrize("can_apt, rc", [("1", 0), ("0", 1)])
def test_bookworm_takes_mesa_from_backports_where_apt_runs(tmp_path, can_apt, rc):
    got, out, err = check(tmp_path, SETUP_OS_ID="debian", SETUP_OS_VERSION="12", SETUP_OS_CODENAME="bookworm",
                          SETUP_MESA_VERSION="22.3.6-1+deb12u1", SETUP_MESA_CANDIDATE="22.3.6-1+deb12u1",
                          SETUP_CAN_APT=can_apt)
    assert got == rc, out + err
    if rc == 0:
        assert "bookworm-backports" in out and "mesa-vulkan-drivers (from backports)" in out


def test_a_new_enough_archive_mesa_is_installed(tmp_path):
    rc, out, err = check(tmp_path, SETUP_OS_ID="debian", SETUP_OS_VERSION="13", SETUP_OS_CODENAME="trixie",
                         SETUP_MESA_VERSION="", SETUP_MESA_CANDIDATE="25.0.7-2", SETUP_CAN_APT="1",
                         SETUP_INSTALLED="libvulkan1")
    assert rc == 0, err
    assert "apt-get install" in out and "glslang-tools" in out and "mesa-vulkan-drivers (from archive)" in out


def test_without_root_the_missing_packages_are_named_and_it_goes_on(tmp_path):
    rc, out, err = check(tmp_path, manifests=("nvidia_icd.json",), SETUP_INSTALLED="libvulkan1 python3-venv")
    assert rc == 0, err
    assert "glslang-tools (glslangValidator compiles the shaders)" in out
    assert "libvulkan1 (" not in out and "mesa-vulkan-drivers" not in out  # installed / not needed with a GPU driver
