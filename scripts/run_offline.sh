#!/usr/bin/env bash
# Runs a decalbench command on an offline machine prepared by scripts/pack_offline.sh:
#   bash scripts/run_offline.sh decalbench doctor
#   bash scripts/run_offline.sh pytest -q            (the test suite, validation layer on)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
if ! ldconfig -p | grep -q libvulkan.so.1 || ! ldconfig -p | grep -q libGLX.so.0; then
  for f in .offline/gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
# The validation layer in a folder of its own (unpacking over / can break the machine).
layers=/tmp/decalbench-layers
if [ ! -d "$layers" ] && ls .offline/layers/*.deb >/dev/null 2>&1; then
  for f in .offline/layers/*.deb; do dpkg -x "$f" "$layers"; done
fi
if [ -d "$layers/usr/share/vulkan/explicit_layer.d" ]; then
  export VK_ADD_LAYER_PATH="$layers/usr/share/vulkan/explicit_layer.d"
  export LD_LIBRARY_PATH="$layers/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
site=/tmp/decalbench-site
if [ ! -d "$site" ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target "$site" .offline/whl/*.whl
fi
export PATH="$root/.offline/bin:$PATH"
export DECALBENCH_SPIRV_CACHE="$root/.offline/spv"
# Run the packed snapshot of the committed tree (see pack_offline.sh).
src="$root/.offline/src"
export PYTHONPATH="$site:$src${PYTHONPATH:+:$PYTHONPATH}"
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ] \
   && [ ! -f /usr/share/vulkan/icd.d/nvidia_icd.json ]; then
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
cmd=$1; shift
cd "$src"
case "$cmd" in
  decalbench) exec python3 -m harness.cli "$@" ;;
  pytest) exec python3 -m pytest -p no:cacheprovider "$@" ;;
  *) exec "$cmd" "$@" ;;
esac
