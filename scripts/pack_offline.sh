#!/usr/bin/env bash
# Packs what decalbench needs to run on an offline x86-64 Linux machine with an NVIDIA (or any
# Vulkan) driver and Python 3.12 but no internet and no glslang: the Vulkan loader (Debian
# debs), the Python dependencies as wheels, and the SPIR-V of every shader variant the suite
# uses (compiled here by running the SPIR-V warm-up), and a snapshot of HEAD to run.
# Output: .offline/ (git-ignored).
# On the offline machine, from the repository root:  bash scripts/run_offline.sh decalbench doctor
set -euo pipefail
cd "$(dirname "$0")/.."
PYVER=${PYVER:-3.12}
out=.offline
mkdir -p "$out/gl" "$out/whl" "$out/spv"
if [ -z "$(ls "$out/gl" 2>/dev/null)" ]; then
  mkdir -p /tmp/amd64/partial
  o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
  apt-get $o update -qq
  # The loader, and the GL vendor-neutral dispatch libraries the NVIDIA ICD (libGLX_nvidia) links to.
  (cd "$out/gl" && apt-get $o download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2 >/dev/null)
fi
if [ -z "$(ls "$out/whl" 2>/dev/null)" ]; then
  plat="--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform manylinux1_x86_64 --platform any"
  for req in vulkan==1.3.275.1 cffi pycparser pandas python-dateutil pytz tzdata six matplotlib contourpy \
             cycler fonttools kiwisolver packaging pyparsing pillow trimesh tqdm; do
    .venv/bin/pip download -q --no-deps --only-binary=:all: --python-version "$PYVER" --implementation cp $plat \
      -d "$out/whl" "$req" || .venv/bin/pip download -q --no-deps -d "$out/whl" "$req"
  done
fi
# The code: a snapshot of the committed tree (HEAD), so edits in progress here never travel.
rm -rf "$out/src" && mkdir -p "$out/src" && git archive HEAD | tar -x -C "$out/src"
# SPIR-V: every shader variant the registered techniques compile, for the default configurations,
# compiled from the snapshot's shaders.
rm -rf "$out/spv" && mkdir -p "$out/spv"
(cd "$out/src" && DECALBENCH_SPIRV_CACHE="$PWD/../spv" ../../.venv/bin/python -m harness.warm_spirv)
du -sh "$out"/*
