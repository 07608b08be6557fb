# Two commands do all set-up on a fresh machine: `make test` and `make reproduce`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    := results/reproduce

.PHONY: test lint reproduce bench bench-scaling view clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests

test: lint
	$(PY) -m pytest -q

# The main job on an embedded default (about 10 min on 2 cores): the tube comparison and the
# Lipschitz table for both systems, closed-loop Monte Carlo of the MPC and of the stabiliser
# alone with the paper's figures, and the feasibility sweep of Fig. 1(d). Smaller than the
# paper's 1000 MPC trajectories until the fast path (issue 5) lands; sizes below.
UNICYCLE_MPC_N ?= 100
QUADROTOR_MPC_N ?= 4
reproduce: $(STAMP)
	$(PY) -m pipeline.run experiment=tubes system=unicycle tubes.reference_width=1.04 hydra.run.dir=$(OUT)/tubes_unicycle
	$(PY) -m pipeline.run experiment=tubes system=quadrotor hydra.run.dir=$(OUT)/tubes_quadrotor
	$(PY) -m pipeline.lipschitz_report --out $(OUT)/lipschitz.md
	$(PY) -m pipeline.run scenario=unicycle_gap sim.n_trajectories=$(UNICYCLE_MPC_N) sim.workers=2 hydra.run.dir=$(OUT)/unicycle_mpc
	$(PY) -m pipeline.run scenario=unicycle_gap sim.controller=stabiliser sim.n_trajectories=1000 hydra.run.dir=$(OUT)/unicycle_stabiliser
	$(PY) -m pipeline.figures --mpc $(OUT)/unicycle_mpc --stabiliser $(OUT)/unicycle_stabiliser --out $(OUT)/figures --name unicycle
	$(PY) -m pipeline.run scenario=quadrotor_obstacle sim.n_trajectories=$(QUADROTOR_MPC_N) sim.workers=2 hydra.run.dir=$(OUT)/quadrotor_mpc
	$(PY) -m pipeline.run scenario=quadrotor_obstacle sim.controller=stabiliser sim.n_trajectories=100 hydra.run.dir=$(OUT)/quadrotor_stabiliser
	$(PY) -m pipeline.figures --mpc $(OUT)/quadrotor_mpc --stabiliser $(OUT)/quadrotor_stabiliser --out $(OUT)/figures --name quadrotor
	rm -rf $(OUT)/sweeps/feasibility
	$(PY) -m pipeline.run -m experiment=feasibility bound=liu,kohler,kohler_union delta=1e-1,2e-2,1e-2,1e-3,1e-5,1e-8 scenario.d_min=0.6,0.8,1.04,1.5,2.0 hydra.sweep.dir=$(OUT)/sweeps/feasibility hydra.callbacks.gather.out_dir=$(OUT)

# Side-by-side timing of the CVXPY reference, the direct fast path and a CasADi/IPOPT NMPC
# (results/bench/bench.{json,md}); bench-scaling adds step time vs horizon and obstacles and
# Monte Carlo wall time vs N. Benchmarks, not tests: they assert nothing about speed.
BENCH_STAMP := $(VENV)/.bench-stamp
$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	touch $@

bench: $(BENCH_STAMP)
	$(PY) -m pipeline.bench --out results/bench

bench-scaling: $(BENCH_STAMP)
	$(PY) -m pipeline.bench --out results/bench --scaling

# Open the newest recording (of any run under results/) in the Rerun viewer.
view: $(STAMP)
	@rrd=$$(ls -t $$(find results -name recording.rrd) 2>/dev/null | head -1); \
	if [ -z "$$rrd" ]; then echo "no recording under results/: run e.g. '$(PY) -m pipeline.run scenario=unicycle_gap'"; exit 1; fi; \
	echo "opening $$rrd"; $(VENV)/bin/rerun "$$rrd"

clean:
	rm -rf $(VENV) outputs multirun results/reproduce
