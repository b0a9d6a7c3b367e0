#!/usr/bin/env bash
# Installs what decalbench needs, then a venv with the project (editable, with the test extras).
# The Vulkan driver: a GPU's own driver where one is installed; else (or with
# DECALBENCH_LAVAPIPE=1) Mesa's CPU driver lavapipe, which has ray queries from Mesa 25 on.
# System packages come from apt on Debian 12/13 and Ubuntu, as root or through sudo; without
# either, what is missing is named and the Python side is set up all the same.
# Idempotent: a stamp keyed on the inputs makes a second run take seconds.
#
# SETUP_CHECK_ONLY=1 runs only the checks and prints the plan (exit 1 where set-up would stop).
# The probed values can be given instead, to run the checks for another machine:
#   SETUP_OS_ID, SETUP_OS_VERSION, SETUP_OS_CODENAME  (/etc/os-release's ID, VERSION_ID, VERSION_CODENAME)
#   SETUP_MESA_VERSION    Mesa's version ("" for none installed)
#   SETUP_MESA_CANDIDATE  the Mesa version apt would install ("" for none)
#   SETUP_ICD_DIRS        the Vulkan driver manifest folders, separated by spaces
#   SETUP_DRI_DIR         where the GPU render nodes are (/dev/dri)
#   SETUP_CAN_APT         1 / 0: whether apt-get can be run (root, or sudo)
#   SETUP_INSTALLED       the system packages installed, separated by spaces
set -euo pipefail
cd "$(dirname "$0")/.."
say() { echo "[setup] $*"; }

# -- probes ------------------------------------------------------------------------------------
osr() { (. /etc/os-release 2>/dev/null && eval "echo \${$1:-}") || true; }
OS_ID=${SETUP_OS_ID-$(osr ID)}
OS_VERSION=${SETUP_OS_VERSION-$(osr VERSION_ID)}
OS_CODENAME=${SETUP_OS_CODENAME-$(osr VERSION_CODENAME)}
ICD_DIRS=${SETUP_ICD_DIRS-/usr/share/vulkan/icd.d /etc/vulkan/icd.d}
DRI_DIR=${SETUP_DRI_DIR-/dev/dri}
SUDO=""
if [ -n "${SETUP_CAN_APT+x}" ]; then
  CAN_APT=$SETUP_CAN_APT
elif ! command -v apt-get >/dev/null; then
  CAN_APT=0
elif [ "$(id -u)" -eq 0 ]; then
  CAN_APT=1
elif command -v sudo >/dev/null && { [ -t 0 ] || sudo -n true 2>/dev/null; }; then
  CAN_APT=1; SUDO=sudo   # a terminal can answer sudo's password prompt
else
  CAN_APT=0
fi
installed() {
  if [ -n "${SETUP_INSTALLED+x}" ]; then case " $SETUP_INSTALLED " in *" $1 "*) return 0;; esac; return 1; fi
  dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "ok installed"
}
mesa_version() {
  if [ -n "${SETUP_MESA_VERSION+x}" ]; then echo "$SETUP_MESA_VERSION"; return; fi
  dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^[0-9]+://' || true
}
mesa_major() { mesa_version | sed -nE 's/^([0-9]+).*/\1/p'; }
mesa_candidate_major() {  # the Mesa apt would install
  if [ -n "${SETUP_MESA_CANDIDATE+x}" ]; then echo "$SETUP_MESA_CANDIDATE" | sed -nE 's/^([0-9]+).*/\1/p'; return; fi
  apt-cache policy mesa-vulkan-drivers 2>/dev/null | sed -nE 's/^ *Candidate: ([0-9]+:)?([0-9]+).*/\2/p' || true
}

# Mesa installs the manifests of all its drivers on every machine (intel, radeon, ... beside
# lvp), so a Mesa GPU driver counts only where the machine has a GPU render node; lvp and the
# virtual-machine drivers never do. Any other manifest (nvidia, amd_icd64, ...) is a vendor's.
MESA_VIRTUAL=" lvp virtio gfxstream "
MESA_GPU=" intel intel_hasvk radeon nouveau freedreno panfrost broadcom asahi powervr imagination v3dv "
gpu_driver() {  # prints the first GPU driver's manifest name
  local d f stem
  for d in $ICD_DIRS; do
    for f in "$d"/*.json; do
      [ -f "$f" ] || continue
      stem=$(basename "$f"); stem=${stem%%_icd*}; stem=${stem%_vk}   # gfxstream_vk_icd.json -> gfxstream
      case "$MESA_VIRTUAL" in *" $stem "*) continue;; esac
      case "$MESA_GPU" in *" $stem "*) ls "$DRI_DIR"/renderD* >/dev/null 2>&1 || continue;; esac
      basename "$f"; return 0
    done
  done
  return 1
}

# -- checks ------------------------------------------------------------------------------------
# Sets LAVAPIPE (1: Mesa's lavapipe is the driver) and MESA_FROM (where a Mesa with ray queries
# comes from: "" already installed or not needed, "backports": Debian 12's own Mesa 22 has no
# VK_KHR_ray_query, bookworm-backports has 25; "archive": the system's own). Returns 1 where
# set-up must stop: no GPU driver and no way to a Mesa with ray queries.
check_vulkan() {
  local gpu major cand
  LAVAPIPE=1; MESA_FROM=""
  if [ "${DECALBENCH_LAVAPIPE:-0}" != 1 ] && gpu=$(gpu_driver); then
    LAVAPIPE=0
    say "Vulkan: the GPU driver of $gpu (Mesa's version does not matter; DECALBENCH_LAVAPIPE=1 would use lavapipe)"
    return 0
  fi
  major=$(mesa_major)
  if [ "${major:-0}" -ge 25 ]; then
    say "Vulkan: lavapipe of Mesa $(mesa_version)"
    return 0
  fi
  if [ "$OS_ID" = debian ] && [ "$OS_CODENAME" = bookworm ] && [ "$CAN_APT" = 1 ]; then
    MESA_FROM=backports
    say "Vulkan: lavapipe of Mesa 25 from bookworm-backports (Mesa ${major:-none} installed)"
    return 0
  fi
  cand=$(mesa_candidate_major)
  if [ "${cand:-0}" -ge 25 ] && [ "$CAN_APT" = 1 ]; then
    MESA_FROM=archive
    say "Vulkan: lavapipe of Mesa $cand from $OS_ID $OS_VERSION's archive (Mesa ${major:-none} installed)"
    return 0
  fi
  # One line: the package, the version there is, why it must be newer; and the other way.
  say "missing: mesa-vulkan-drivers >= 25 (Mesa ${major:-none} installed, ${cand:-none} offered on $OS_ID $OS_VERSION;" \
      "lavapipe has VK_KHR_ray_query from Mesa 25), or a GPU's Vulkan driver" >&2
  return 1
}

# The system packages and what each is for.
PKGS="libvulkan1 glslang-tools vulkan-validationlayers python3-venv vulkan-tools spirv-tools libopenctm1 chromium chromium-driver"
why() {
  case "$1" in
    libvulkan1) echo "the Vulkan loader";;
    glslang-tools) echo "glslangValidator compiles the shaders";;
    vulkan-validationlayers) echo "the tests run under the validation layer";;
    python3-venv) echo "python3 -m venv makes the virtualenv";;
    vulkan-tools) echo "vulkaninfo, to look into a device";;
    spirv-tools) echo "spirv-dis and spirv-val, to look into a compiled shader";;
    libopenctm1) echo "decodes the OpenCTM source that scenes --fetch sponza converts";;
    chromium|chromium-driver) echo "the results site's tests run in headless Chromium";;
  esac
}
missing_packages() {  # Mesa apart: it may have to come from backports
  local p out=""
  for p in $PKGS; do installed "$p" || out="$out $p"; done
  echo "${out# }"
}

plan() {
  check_vulkan || return 1
  MISSING=$(missing_packages)
  if [ "$LAVAPIPE" = 1 ] && [ -z "$MESA_FROM" ] && ! installed mesa-vulkan-drivers; then
    MESA_FROM=archive  # none installed, and the check found the archive's new enough
  fi
  if [ -z "$MISSING$MESA_FROM" ]; then say "system packages: all there"
  elif [ "$CAN_APT" = 1 ]; then say "system packages: apt-get install $MISSING${MESA_FROM:+ mesa-vulkan-drivers (from $MESA_FROM)}"
  else
    say "not root, no sudo (or no apt): system packages left alone; missing:"
    for p in $MISSING; do say "  $p ($(why "$p"))"; done
  fi
}

if [ "${SETUP_CHECK_ONLY:-0}" = 1 ]; then
  plan
  exit $?
fi

VENV=${DECALBENCH_VENV:-.venv}
stamp="$VENV/.setup-stamp"
# glslang in the key: one installed since the last run is a reason to check again.
key=$( (cat pyproject.toml setup.py scripts/setup.sh; uname -m; command -v glslangValidator || true) | sha256sum | cut -c1-16)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ]; then
  exit 0
fi
plan || exit 1
if [ -n "$MISSING$MESA_FROM" ] && [ "$CAN_APT" = 1 ]; then
  export DEBIAN_FRONTEND=noninteractive
  if [ "$MESA_FROM" = backports ] && ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/decalbench-backports.list >/dev/null
  fi
  $SUDO apt-get update -qq
  if [ "$MESA_FROM" = backports ]; then
    $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
  elif [ "$MESA_FROM" = archive ]; then
    MISSING="$MISSING mesa-vulkan-drivers"
  fi
  # shellcheck disable=SC2086  # a list of package names
  [ -z "${MISSING// /}" ] || $SUDO apt-get install -y -qq $MISSING >/dev/null
  unset SETUP_MESA_VERSION SETUP_INSTALLED
  check_vulkan || exit 1   # what apt installed, not what it was asked for
fi
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV" || { say "python3 -m venv failed: install python3-venv ($(why python3-venv))" >&2; exit 1; }
fi
"$VENV/bin/pip" install -q --upgrade pip >/dev/null
"$VENV/bin/pip" install -q -e ".[test]"
command -v glslangValidator >/dev/null || say "glslangValidator is missing: only prebuilt SPIR-V runs (install glslang-tools)"
echo "$key" > "$stamp"
say "done"
