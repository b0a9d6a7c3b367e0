# The two commands of the README. Both install what is missing first (idempotent).
PY := .venv/bin/python
.PHONY: setup bench test regress clean-cache

setup:
	@bash scripts/setup.sh

# The suite's main job on a built-in scene: render it with the reference technique, write a
# PNG and print the GPU time per pass.
bench: setup
	.venv/bin/decalbench doctor
	.venv/bin/decalbench render --scene floor --decals 1000 --lights 1000 --layers 2 \
	  --resolution 320x180 --frames 10 -o out/bench-floor.png --heatmap out/bench-floor-candidates.png

test: setup
	$(PY) -m pytest -q

clean-cache:
	rm -rf $${DECALBENCH_SPIRV_CACHE:-$$HOME/.cache/decalbench/spirv}
