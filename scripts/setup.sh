#!/usr/bin/env bash
# Installs what decalbench needs on Debian 12 (bookworm) or 13 (trixie): Mesa's lavapipe with
# ray queries (Mesa >= 25), glslang, spirv-tools, the Khronos validation layers, then a venv
# with the project. Idempotent: a stamp keyed on the inputs makes a second run take seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${DECALBENCH_VENV:-.venv}
stamp="$VENV/.setup-stamp"
key=$( (cat pyproject.toml scripts/setup.sh; uname -m) | sha256sum | cut -c1-16)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ] && command -v glslangValidator >/dev/null; then
  exit 0
fi

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
. /etc/os-release
pkgs="mesa-vulkan-drivers libvulkan1 vulkan-tools glslang-tools spirv-tools vulkan-validationlayers python3-venv"
mesa_major() { dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^([0-9]+:)?([0-9]+).*/\2/'; }
need_apt=0
for p in $pkgs; do dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || need_apt=1; done
[ "$(mesa_major || echo 0)" -ge 25 ] 2>/dev/null || need_apt=1
if [ "$need_apt" = 1 ]; then
  echo "[setup] installing system packages for Debian $VERSION_CODENAME"
  export DEBIAN_FRONTEND=noninteractive
  if [ "$VERSION_CODENAME" = bookworm ]; then
    # Debian 12's own Mesa (22.x) has no VK_KHR_ray_query; bookworm-backports has Mesa 25.
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/decalbench-backports.list >/dev/null
    fi
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
    $SUDO apt-get install -y -qq vulkan-tools glslang-tools spirv-tools vulkan-validationlayers python3-venv >/dev/null
  else
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq $pkgs >/dev/null
  fi
fi
if [ "$(mesa_major)" -lt 25 ]; then
  echo "[setup] Mesa $(mesa_major) has no ray queries; decalbench needs Mesa >= 25" >&2
  exit 1
fi
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install -q --upgrade pip >/dev/null
"$VENV/bin/pip" install -q -e ".[test]"
echo "$key" > "$stamp"
echo "[setup] done"
