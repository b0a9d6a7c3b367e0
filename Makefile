# The two commands of the README. Both install what is missing first (idempotent).
PY := .venv/bin/python
# The Slurm cluster of test-slurm needs root: sudo where the caller is not.
SUDO := $(shell [ "$$(id -u)" -eq 0 ] || echo sudo)
.PHONY: setup bench test test-wheel spirv test-slurm regress clean-cache

setup:
	@bash scripts/setup.sh

# The suite's main job: the paper reproduction, quick version, on the built-in scene;
# writes out/paper-quick/table.md (tables, claims check) and its plots, then the browsable site
# of that run in out/site/. The committed run in results/paper/lavapipe/ came from
# `decalbench paper --quick --out results/paper/lavapipe`.
bench: setup
	.venv/bin/decalbench doctor
	.venv/bin/decalbench paper --quick --out out/paper-quick
	.venv/bin/decalbench report out/paper-quick --out out/site

test: setup
	$(PY) -m pytest -q

# The wheel as a user installs it: built here, installed into a fresh venv outside the checkout,
# doctor, render and compare run from an empty directory without glslang (scripts/wheel_check.sh).
test-wheel: setup
	bash scripts/wheel_check.sh

# The SPIR-V a wheel built here carries (setup.py copies build/spirv into it): the variants of
# render and compare at their defaults, compiled into a folder of their own so it holds no other.
# (`python -m harness.warm_spirv` without --defaults compiles every variant: minutes, not seconds.)
spirv: setup
	rm -rf build/spirv
	DECALBENCH_SPIRV_CACHE=build/spirv $(PY) -m harness.warm_spirv --defaults >/dev/null

# decalbench slurm against a real Slurm: a one-node cluster on this host (root; installs
# slurm-wlm and munge where missing), then the tests that submit to it.
test-slurm: setup
	$(SUDO) bash scripts/slurm_local.sh
	DECALBENCH_SLURM=1 $(PY) -m pytest -q tests/test_slurm.py; rc=$$?; $(SUDO) bash scripts/slurm_local.sh stop; exit $$rc

# The performance regression gate: this checkout A/B against the baseline commit (docs/regress.md).
regress: setup
	.venv/bin/decalbench regress

clean-cache:
	rm -rf $${DECALBENCH_SPIRV_CACHE:-$${XDG_CACHE_HOME:-$$HOME/.cache}/decalbench/spirv}
