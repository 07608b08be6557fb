# Two commands do all set-up on a fresh machine: `make test` and `make reproduce`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    := results/reproduce

.PHONY: test lint reproduce view clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests

test: lint
	$(PY) -m pytest -q

# The main job on the embedded default: tube comparison for both paper systems.
reproduce: $(STAMP)
	$(PY) -m pipeline.run experiment=tubes system=unicycle tubes.reference_width=1.04 hydra.run.dir=$(OUT)/tubes_unicycle
	$(PY) -m pipeline.run experiment=tubes system=quadrotor hydra.run.dir=$(OUT)/tubes_quadrotor
	$(PY) -m pipeline.lipschitz_report --out $(OUT)/lipschitz.md

# Open the newest recording (of any run under results/) in the Rerun viewer.
view: $(STAMP)
	@rrd=$$(ls -t $$(find results -name recording.rrd) 2>/dev/null | head -1); \
	if [ -z "$$rrd" ]; then echo "no recording under results/: run e.g. '$(PY) -m pipeline.run scenario=unicycle_gap'"; exit 1; fi; \
	echo "opening $$rrd"; $(VENV)/bin/rerun "$$rrd"

clean:
	rm -rf $(VENV) outputs multirun results/reproduce
