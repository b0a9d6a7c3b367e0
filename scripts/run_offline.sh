#!/usr/bin/env bash
# Runs a decalbench command on an offline machine prepared by scripts/pack_offline.sh:
#   bash scripts/run_offline.sh decalbench doctor
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ldconfig -p | grep -q libvulkan.so.1 || ! ldconfig -p | grep -q libGLX.so.0; then
  for f in .offline/gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
if [ ! -d /tmp/decalbench-site ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/decalbench-site .offline/whl/*.whl
fi
root=$PWD
export DECALBENCH_SPIRV_CACHE="$root/.offline/spv"
# Run the packed snapshot of the committed tree (see pack_offline.sh).
src="$root/.offline/src"
export PYTHONPATH="/tmp/decalbench-site:$src${PYTHONPATH:+:$PYTHONPATH}"
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ] \
   && [ ! -f /usr/share/vulkan/icd.d/nvidia_icd.json ]; then
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
cmd=$1; shift
case "$cmd" in
  decalbench) cd "$src" && exec python3 -m harness.cli "$@" ;;
  *) exec "$cmd" "$@" ;;
esac
