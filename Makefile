# The two commands of the README. Both install what is missing first (idempotent).
PY := .venv/bin/python
# The Slurm cluster of test-slurm needs root: sudo where the caller is not.
SUDO := $(shell [ "$$(id -u)" -eq 0 ] || echo sudo)
.PHONY: setup bench test test-slurm regress clean-cache

setup:
	@bash scripts/setup.sh

# The suite's main job: the paper reproduction, quick version, on the built-in scene;
# writes out/paper-quick/table.md (tables, claims check) and its plots. The committed run in
# results/paper/lavapipe/ came from `decalbench paper --quick --out results/paper/lavapipe`.
bench: setup
	.venv/bin/decalbench doctor
	.venv/bin/decalbench paper --quick --out out/paper-quick

test: setup
	$(PY) -m pytest -q

# decalbench slurm against a real Slurm: a one-node cluster on this host (root; installs
# slurm-wlm and munge where missing), then the tests that submit to it.
test-slurm: setup
	$(SUDO) bash scripts/slurm_local.sh
	DECALBENCH_SLURM=1 $(PY) -m pytest -q tests/test_slurm.py; rc=$$?; $(SUDO) bash scripts/slurm_local.sh stop; exit $$rc

# The performance regression gate: this checkout A/B against the baseline commit (docs/regress.md).
regress: setup
	.venv/bin/decalbench regress

clean-cache:
	rm -rf $${DECALBENCH_SPIRV_CACHE:-$$HOME/.cache/decalbench/spirv}
