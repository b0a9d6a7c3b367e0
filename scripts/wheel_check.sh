#!/usr/bin/env bash
# The wheel as a user gets it: built from this checkout, installed into a fresh venv outside it
# (dependencies from PyPI), then doctor, render and compare run from an empty directory with
# no glslangValidator on PATH and an empty cache, so the SPIR-V the wheel carries has to do.
#   WHEEL_CHECK_KEEP=1 keeps the work folder (printed) to look at afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
repo=$PWD
PY=${DECALBENCH_VENV:-.venv}/bin/python
work=$(mktemp -d "${TMPDIR:-/tmp}/decalbench-wheel.XXXXXX")
[ "${WHEEL_CHECK_KEEP:-0}" = 1 ] && echo "wheel-check: work folder $work" || trap 'rm -rf "$work"' EXIT
step() { echo "wheel-check: $* ($(( $(date +%s) - start )) s)"; }

step "compiling the default variants' SPIR-V"
DECALBENCH_SPIRV_CACHE="$work/spirv" "$PY" -m harness.warm_spirv --defaults > "$work/spirv.log" 2>&1 \
  || { cat "$work/spirv.log" >&2; exit 1; }
step "building the wheel"
DECALBENCH_WHEEL_SPIRV="$work/spirv" "$PY" -m pip wheel -q --no-deps . -w "$work/whl"
step "installing $(basename "$work"/whl/*.whl) into a fresh venv"
# The checkout's pip installs into the new venv, and without byte-compiling: a venv's own pip
# (ensurepip) and the .pyc of pandas and matplotlib would take most of this check's time.
python3 -m venv --without-pip "$work/venv"
"$PY" -m pip --python "$work/venv/bin/python" install -qq --no-compile --disable-pip-version-check "$work"/whl/*.whl

mkdir "$work/run" && cd "$work/run"
# PATH holds only the venv: no compiler, no checkout; the caches start empty.
run() { env -u DECALBENCH_SPIRV_CACHE -u DECALBENCH_SCENE_CACHE -u DECALBENCH_SCENES -u PYTHONPATH \
          PATH="$work/venv/bin" XDG_CACHE_HOME="$work/cache" "$work/venv/bin/decalbench" "$@"; }
step "doctor"
run doctor > doctor.txt || { cat doctor.txt; exit 1; }
grep -q "shader compiler: none; [1-9][0-9]* prebuilt" doctor.txt \
  || { echo "wheel-check: doctor does not report the prebuilt SPIR-V:" >&2; grep "shader compiler" doctor.txt >&2; exit 1; }
step "render"
run render --scene floor --decals 50 --resolution 64x36 -o x.png >/dev/null
[ -s x.png ] || { echo "wheel-check: render wrote no x.png in the working directory" >&2; exit 1; }
step "compare"
run compare --scene floor --decals 20 --resolution 48x32 > compare.txt || { cat compare.txt; exit 1; }
grep -q "ray-query" compare.txt || { echo "wheel-check: compare printed no ray-query row:" >&2; cat compare.txt >&2; exit 1; }
step "report"  # its templates are package data: a wheel without them fails here
run report "$repo/results/paper/lavapipe" --out site > report.txt || { cat report.txt; exit 1; }
[ -s site/index.html ] || { echo "wheel-check: report wrote no site/index.html" >&2; exit 1; }
shared=$repo/../shared/scenes
if [ -f "$shared/zdm2/zdm2.glb" ]; then
  step "scenes --fetch zdm2 from a local server, then render it"
  # The shared folder served over HTTP on 127.0.0.1 stands in for the scene's public source.
  port=$("$work/venv/bin/python" -c "import socket; s=socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")
  "$work/venv/bin/python" -m http.server -b 127.0.0.1 -d "$shared" "$port" >/dev/null 2>&1 &
  server=$!
  trap 'kill $server 2>/dev/null; [ "${WHEEL_CHECK_KEEP:-0}" = 1 ] || rm -rf "$work"' EXIT
  for _ in $(seq 50); do (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break; sleep 0.1; done
  DECALBENCH_SCENE_URL_BASE="http://127.0.0.1:$port" run scenes --fetch zdm2 > fetch.txt \
    || { cat fetch.txt; exit 1; }
  grep -q "SHA-256 checked" fetch.txt || { echo "wheel-check: scenes --fetch zdm2 said:" >&2; cat fetch.txt >&2; exit 1; }
  run render --scene zdm2 --decals 50 --lights 20 --resolution 64x36 -o zdm2.png >/dev/null
  [ -s zdm2.png ] || { echo "wheel-check: render --scene zdm2 wrote no zdm2.png" >&2; exit 1; }
else
  step "no shared scenes beside the checkout ($shared): the fetch step is left out"
fi
step "done"
