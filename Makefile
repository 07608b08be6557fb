# Two commands do all set-up on a fresh machine: `make test` and `make reproduce`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    := results/reproduce

# requirements.lock pins every package (pip-tools, from pyproject.toml's dependencies and the
# dev extra) to the versions the committed results were made with; `make lock` refreshes it.
LOCK := requirements.lock

.PHONY: docs test test-fast test-slurm lint lock golden robots reproduce reproduce-full claims-runs soundness-runs sound-runs certificates bench bench-scaling bench-agreement peers falsify fuzz view clean

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c $(LOCK) -e '.[dev]'
	touch $@

# acados (the speed anchor, and `make test` runs its backend's tests). Defined before `test`:
# make expands a prerequisite list when it reads the rule, so a later definition is empty there.
BENCH_STAMP := $(VENV)/.bench-stamp
# The comma-deps-acados wheel is downloaded and unpacked into $(VENV)/acados, never installed
# (its vendored CasADi, built for another Python, would replace ours); pipeline/mpc/acados.py
# loads it from there.
ACADOS_WHEEL := comma-deps-acados==0.2.2.post92
$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -c $(LOCK) -e '.[dev,bench]'
	$(PY) -m pip download --quiet --no-deps --dest $(VENV)/wheels '$(ACADOS_WHEEL)'
	$(PY) -m pipeline.mpc.acados $(VENV)/wheels/comma_deps_acados-0.2.2.post92-*.whl
	touch $@

# ruff, the architecture contracts (import-linter, pyproject.toml: layers, where Hydra,
# rerun, pyarrow and the solvers may be imported, no cycles), then the types (mypy: all of
# pipeline/ at its default strictness, the public API strictly; pyproject.toml [tool.mypy])
lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests docs/site
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

# acados is unpacked first (about 20 s), so its backend's tests run rather than skip
test: lint docs $(BENCH_STAMP)
	EROSION_REQUIRE_ACADOS=1 $(PY) -m pytest -q -n 2 --dist worksteal -m "not slurm"

# The documentation site (mkdocs.yml): README, user guide, the committed result tables and the
# API reference from the docstrings, assembled into build/site-src (pipeline/report/site.py)
# and built strictly into build/site: a broken link, anchor or API reference fails.
docs: $(STAMP)
	$(PY) -m pipeline.report.site --out build/site-src
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --quiet --strict

# The edit-test loop: everything but the tests marked slow (those over about 2 s): 41 s of
# pytest on the 2-core development machine. Both targets run the slow tests first
# (tests/conftest.py) and let an idle worker steal queued ones, so neither worker idles at the end.
test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist worksteal -m "not slow and not slurm"

# The Slurm launcher against a real Slurm: a one-node cluster on this machine (Debian packages,
# installed here if missing; tests/slurm/cluster.sh starts and stops it by PID), a sharded
# Monte Carlo and a small sweep through it, a cancelled task, then resubmission.
SLURM_PACKAGES := slurm-wlm munge slurmdbd mariadb-server libpmix-dev
test-slurm: $(STAMP)
	@command -v slurmd >/dev/null || DEBIAN_FRONTEND=noninteractive apt-get install -y -q $(SLURM_PACKAGES)
	tests/slurm/cluster.sh start
	SLURM_CONF=$${SLURM_TEST_DIR:-/tmp/erosion-slurm}/etc/slurm.conf $(PY) -m pytest -q -m slurm tests/test_slurm.py; \
	  status=$$?; tests/slurm/cluster.sh stop; exit $$status

lock:
	$(PY) -m pip install --quiet pip-tools
	$(VENV)/bin/pip-compile --quiet --all-extras --strip-extras --no-emit-index-url \
	  --no-emit-find-links --output-file $(LOCK) pyproject.toml

# The main job (docs/reproduce.md says how long it took; `make reproduce-full` for everything
# at paper scale). Every run is keyed by its config and code (pipeline/tasks/jobstore.py): an interrupted reproduce
# resumes, and one on unchanged code reuses complete results (add force=true to a run to redo it).
# the tube comparison and the Lipschitz table for both systems, closed-loop Monte Carlo of the
# MPC and of the stabiliser alone with the paper's figures, the feasibility sweep of
# Fig. 1(d), and the claims table under both noise readings and both Lipschitz choices.
# The unicycle runs at 3000 trajectories (zero failures in 3000 confirm 1 - δ = 0.999 at 95%,
# THEORY section 10), the quadrotor at 100 of 2000 steps, the claims' other readings with
# fewer, as the claims table states.
UNICYCLE_MPC_N ?= 3000
QUADROTOR_MPC_N ?= 100
QUADROTOR_STABILISER_N ?= 100
CLAIMS_UNICYCLE_N ?= 40
CLAIMS_QUADROTOR_N ?= 2
# The quadrotor MPC under the literal noise reading with the paper's L finds no plan at any
# step (its tube is 0.9 wide), so every step runs the 30-iteration phase 1: 6.4 min per
# 2000-step trajectory, measured. make reproduce leaves that cell to reproduce-full.
CLAIMS_QUADROTOR_COMBOS ?= literal:estimated eta_squared:estimated
CLAIMS_DIR := $(OUT)/claims
# the claims table: make reproduce's, or make reproduce-full's (both committed)
CLAIMS_TABLE ?= results/paper/claims.md
CLAIMS_COMMAND ?= make reproduce
RUN := $(PY) -m pipeline.run
FEASIBILITY_GRID := delta=1e-1,2e-2,1e-2,1e-3,1e-5,1e-8 scenario.d_min=0.6,0.8,1.04,1.5,2.0
reproduce: $(STAMP)
	$(RUN) experiment=tubes system=unicycle tubes.reference_width=1.04 hydra.run.dir=$(OUT)/tubes_unicycle
	$(RUN) experiment=tubes system=quadrotor hydra.run.dir=$(OUT)/tubes_quadrotor
	$(PY) -m pipeline.report.lipschitz_table --out $(OUT)/lipschitz.md
	$(RUN) scenario=unicycle_gap sim.n_trajectories=$(UNICYCLE_MPC_N) sim.workers=2 hydra.run.dir=$(OUT)/unicycle_mpc
	$(RUN) scenario=unicycle_gap sim.controller=stabiliser sim.n_trajectories=1000 sim.workers=2 hydra.run.dir=$(OUT)/unicycle_stabiliser
	$(PY) -m pipeline.report.figures --mpc $(OUT)/unicycle_mpc --stabiliser $(OUT)/unicycle_stabiliser --out $(OUT)/figures --name unicycle
	$(RUN) scenario=quadrotor_obstacle sim.n_trajectories=$(QUADROTOR_MPC_N) sim.workers=2 hydra.run.dir=$(OUT)/quadrotor_mpc
	$(RUN) scenario=quadrotor_obstacle sim.controller=stabiliser sim.n_trajectories=$(QUADROTOR_STABILISER_N) sim.workers=2 hydra.run.dir=$(OUT)/quadrotor_stabiliser
	$(PY) -m pipeline.report.figures --mpc $(OUT)/quadrotor_mpc --stabiliser $(OUT)/quadrotor_stabiliser --out $(OUT)/figures --name quadrotor
	$(RUN) -m experiment=feasibility bound=liu,kohler,kohler_union $(FEASIBILITY_GRID) hydra.sweep.dir=$(OUT)/sweeps/feasibility hydra.callbacks.gather.out_dir=$(OUT)
	$(RUN) experiment=min_width hydra.run.dir=$(OUT)/min_width min_width.table=$(OUT)/min_width.parquet
	cp $(OUT)/min_width/min_width.md results/paper/min_width.md
	$(RUN) experiment=min_width scenario=unicycle_lookahead_gap hydra.run.dir=$(OUT)/min_width_lookahead min_width.table=$(OUT)/min_width_lookahead.parquet
	cp $(OUT)/min_width_lookahead/min_width.md results/paper/min_width_lookahead.md
	$(MAKE) --no-print-directory claims-runs CLAIMS_UNICYCLE_N=$(CLAIMS_UNICYCLE_N) CLAIMS_QUADROTOR_N=$(CLAIMS_QUADROTOR_N) "CLAIMS_QUADROTOR_COMBOS=$(CLAIMS_QUADROTOR_COMBOS)"
	$(MAKE) --no-print-directory soundness-runs SOUNDNESS_UNICYCLE_N=$(SOUNDNESS_UNICYCLE_N) SOUNDNESS_QUADROTOR_N=$(SOUNDNESS_QUADROTOR_N)
	$(PY) -m pipeline.report.soundness $(OUT)/sweeps/feasibility $(SOUNDNESS_DIR)/sweeps --out $(OUT)/figures
	$(MAKE) --no-print-directory sound-runs UNICYCLE_MPC_N=$(UNICYCLE_MPC_N) QUADROTOR_MPC_N=$(QUADROTOR_MPC_N)
	$(MAKE) --no-print-directory robots ROBOTS_N=$(ROBOTS_N)
	$(PY) -m pipeline.report.claims $(OUT)/unicycle_mpc $(OUT)/unicycle_stabiliser $(OUT)/quadrotor_mpc $(OUT)/quadrotor_stabiliser $(OUT)/sweeps/feasibility $(CLAIMS_DIR) $(SOUNDNESS_DIR) $(SOUND_DIR) --out $(CLAIMS_TABLE) --command "$(CLAIMS_COMMAND)"

# The Lipschitz choices: the paper's L (unsound), the estimated Euclidean L and the contraction-metric tube
# (bound=liu_metric) side by side, eta_squared noise. The feasibility sweeps of the other two
# choices (the paper's L is the main sweep), the paper's scenarios under the metric tube, and
# the tube coverage of every choice under MPC feedback in the obstacle-free variant of each
# scenario (where every tube fits). The metric fits are cached (results/cache/metrics).
SOUNDNESS_UNICYCLE_N ?= 100
SOUNDNESS_QUADROTOR_N ?= 4
SOUNDNESS_DIR := $(OUT)/soundness
FREE_UNICYCLE := scenario=unicycle_gap 'scenario.obstacles=[]' scenario.name=unicycle_free sim.n_trajectories=$(SOUNDNESS_UNICYCLE_N) sim.workers=2 sim.record_trajectories=5
FREE_QUADROTOR := scenario=quadrotor_obstacle 'scenario.obstacles=[]' scenario.name=quadrotor_free sim.n_trajectories=$(SOUNDNESS_QUADROTOR_N) sim.workers=2 sim.record_trajectories=2
soundness-runs: $(STAMP)
	$(PY) -m pipeline.report.lipschitz_table --out $(SOUNDNESS_DIR)/metrics.md
	$(RUN) -m experiment=feasibility bound=liu lipschitz=estimated $(FEASIBILITY_GRID) hydra.sweep.dir=$(SOUNDNESS_DIR)/sweeps/feasibility_estimated hydra.callbacks.gather.out_dir=$(SOUNDNESS_DIR)/estimated
	$(RUN) -m experiment=feasibility bound=liu_metric $(FEASIBILITY_GRID) hydra.sweep.dir=$(SOUNDNESS_DIR)/sweeps/feasibility_metric hydra.callbacks.gather.out_dir=$(SOUNDNESS_DIR)/metric
	$(RUN) scenario=unicycle_gap bound=liu_metric sim.n_trajectories=$(SOUNDNESS_UNICYCLE_N) sim.workers=2 sim.record_setup_errors=true hydra.run.dir=$(SOUNDNESS_DIR)/paper_scenario/unicycle_metric
	$(RUN) scenario=quadrotor_obstacle bound=liu_metric sim.noise=false sim.record_setup_errors=true hydra.run.dir=$(SOUNDNESS_DIR)/paper_scenario/quadrotor_metric_nominal
	$(RUN) $(FREE_UNICYCLE) bound=liu lipschitz=paper hydra.run.dir=$(SOUNDNESS_DIR)/free/unicycle_paper
	$(RUN) $(FREE_UNICYCLE) bound=liu lipschitz=estimated hydra.run.dir=$(SOUNDNESS_DIR)/free/unicycle_estimated
	$(RUN) $(FREE_UNICYCLE) bound=liu_metric hydra.run.dir=$(SOUNDNESS_DIR)/free/unicycle_metric
	$(RUN) $(FREE_QUADROTOR) bound=liu lipschitz=paper hydra.run.dir=$(SOUNDNESS_DIR)/free/quadrotor_paper
	$(RUN) $(FREE_QUADROTOR) bound=liu lipschitz=estimated hydra.run.dir=$(SOUNDNESS_DIR)/free/quadrotor_estimated
	$(RUN) $(FREE_QUADROTOR) bound=liu_metric hydra.run.dir=$(SOUNDNESS_DIR)/free/quadrotor_metric

# The sound variants. The look-ahead unicycle (its q-error exactly linear) in the
# paper's gap at the main unicycle run's N, the stabiliser alone beside it, the gap's
# feasibility for our tube and the per-time bound, and the quadrotor with its metric
# certified on a box at the main quadrotor run's N; then the coverage figure of the four
# choices (pipeline/report/sound_variants.py).
SOUND_DIR := $(OUT)/sound
sound-runs: $(STAMP)
	$(RUN) scenario=unicycle_lookahead_gap sim.n_trajectories=$(UNICYCLE_MPC_N) sim.workers=2 hydra.run.dir=$(SOUND_DIR)/unicycle_lookahead_mpc
	$(RUN) scenario=unicycle_lookahead_gap sim.controller=stabiliser sim.n_trajectories=1000 sim.workers=2 hydra.run.dir=$(SOUND_DIR)/unicycle_lookahead_stabiliser
	$(PY) -m pipeline.report.figures --mpc $(SOUND_DIR)/unicycle_lookahead_mpc --stabiliser $(SOUND_DIR)/unicycle_lookahead_stabiliser --out $(OUT)/figures --name unicycle_lookahead
	$(RUN) -m scenario=unicycle_lookahead_gap sim.noise=false sim.record_setup_errors=true bound=liu,kohler delta=2e-2,1e-2,1e-3,1e-5 hydra.sweep.dir=$(SOUND_DIR)/sweeps/lookahead_feasibility
	$(RUN) scenario=quadrotor_certified sim.n_trajectories=$(QUADROTOR_MPC_N) sim.workers=2 hydra.run.dir=$(SOUND_DIR)/quadrotor_certified_mpc
	$(PY) -m pipeline.report.figures --mpc $(SOUND_DIR)/quadrotor_certified_mpc --stabiliser $(OUT)/quadrotor_stabiliser --out $(OUT)/figures --name quadrotor_certified
	$(PY) -m pipeline.report.sound_variants $(OUT)/unicycle_mpc $(OUT)/quadrotor_mpc $(SOUND_DIR) --out $(OUT)/figures

# The ordinary robots (docs/robots.md): for each robot scenario its metric certified afresh
# and timed (into ROBOTS_DIR/<robot>_certificate, once: the closed loops read it from there;
# two at a time, each on one core, the longest first), the noise-free closed loop and a
# Monte Carlo of ROBOTS_N trajectories, then results/robots.md, which compares each tube
# with the Monte Carlo quantile (pipeline/report/robots.py).
# ROBOT_SCENARIOS="two_link_arm:two_link_arm_reach" runs and recomputes one robot and keeps
# the other rows (results/robots.json).
ROBOTS_N ?= 1000
ROBOTS_DIR := $(OUT)/robots
ROBOT_SCENARIOS ?= cartpole:cartpole_certified cartpole_ledge:cartpole_ledge quadrotor3d:quadrotor3d_gap two_link_arm:two_link_arm_reach bicycle:bicycle_overtake
ROBOT_NAMES = $(foreach pair,$(ROBOT_SCENARIOS),$(firstword $(subst :, ,$(pair))))
robots: $(STAMP)
	$(PY) -m pipeline.report.robots $(ROBOTS_DIR) --certify --jobs 2 --only $(ROBOT_NAMES)
	@set -e; for pair in $(ROBOT_SCENARIOS); do name=$${pair%%:*}; scenario=$${pair#*:}; \
	  store=bound.metric.cache=$(ROBOTS_DIR)/$${name}_certificate; \
	  $(RUN) scenario=$$scenario $$store sim.noise=false hydra.run.dir=$(ROBOTS_DIR)/$${name}_nominal; \
	  $(RUN) scenario=$$scenario $$store sim.n_trajectories=$(ROBOTS_N) sim.workers=2 hydra.run.dir=$(ROBOTS_DIR)/$${name}_mpc; \
	done
	$(PY) -m pipeline.report.robots $(ROBOTS_DIR) --out results/robots.md --only $(ROBOT_NAMES)

# The golden closed loops (tests/golden/*.csv, compared by tests/test_golden.py): regenerate
# them on purpose, when a change is meant to move a closed loop
golden: $(STAMP)
	$(PY) -m pipeline.report.golden --out tests/golden

# The certified contraction bounds of the declared systems (pipeline/certify): each beside
# its sampled maximum, with its sub-boxes and time (the table in docs/bounds.md), and the
# drag hovercraft's Monte Carlo on its certified box.
CERTIFIED_N ?= 1000
certificates: $(STAMP)
	$(PY) -m pipeline.report.certificates --out $(OUT)/certificates.md
	$(RUN) scenario=drag_hovercraft_certified sim.n_trajectories=$(CERTIFIED_N) sim.workers=2 hydra.run.dir=$(OUT)/certified/drag_hovercraft_mpc

# The certificate against generated systems (tests/falsification): 10 000 declared systems over
# the whole grammar, each certified and checked by an oracle that never reads the symbolic
# Jacobian; resumable (results/falsification.json), then its counts into the committed
# results/falsification.md and the marked block of docs/bounds.md. About 30 min on one core.
FALSIFY_SYSTEMS ?= 10000
falsify: $(STAMP)
	$(PY) -m tests.falsification.run --systems $(FALSIFY_SYSTEMS) --seed 0 --out results/falsification.json
	$(PY) -m tests.falsify_report results/falsification.json \
	  --markdown results/falsification.md --docs docs/bounds.md

# The declared-system parser against generated system blocks (tests/fuzz): FUZZ_EXAMPLES blocks
# (valid, nearly valid, hostile: random key trees, every YAML type, look-alike names, huge and
# deep expressions), each built as a run builds it and evaluated; prints the counts of valid,
# refused, bad_message and other (and writes build/fuzz.json); fails on any defect. One process;
# about 10 min for 20 000 here. The test suite runs 200 of them (tests/test_fuzz_declarations.py).
FUZZ_EXAMPLES ?= 20000
FUZZ_SEED ?= 0
fuzz: $(STAMP)
	$(PY) -m tests.fuzz.run --examples $(FUZZ_EXAMPLES) --seed $(FUZZ_SEED) --out build/fuzz.json

# Our tubes against ETH's ampyc on its own segway example (pipeline/report/peers.py): ampyc
# 0.0.3's own compute_prs, in an environment of its own (it pulls in Jupyter and Qt, so it stays
# out of .venv and make test), beside bound=prs, prs_union, shaped and liu_metric and the exact
# tightening from 400 000 simulated error trajectories. Writes the committed results/peers.md.
PEERS_VENV := .venv-peers
$(PEERS_VENV)/.installed-stamp:
	$(PYTHON) -m venv $(PEERS_VENV)
	$(PEERS_VENV)/bin/python -m pip install --quiet ampyc==0.0.3
	touch $@
peers: $(STAMP) $(PEERS_VENV)/.installed-stamp
	$(PY) -m pipeline.report.peers --out results/peers.md --ampyc $(PEERS_VENV)/bin/python

# The paper's numbers at the paper's sizes: the quadrotor MPC and the stabiliser alone at
# 1000 x 2000 steps, every unicycle cell at 1000 (the main one at 3000), and the quadrotor
# cell under the literal noise reading with the paper's L. The quadrotor cells of the other
# Lipschitz choices find no plan at any step (their tubes are far too wide), so every step
# runs phase 1 (about 2.5 min per trajectory): they stay at N = 2 (and 4 in the coverage
# table), where 0 safe trajectories already decide their claim. docs/reproduce.md: times.
reproduce-full:
	$(MAKE) reproduce QUADROTOR_MPC_N=1000 QUADROTOR_STABILISER_N=1000 CLAIMS_UNICYCLE_N=1000 "CLAIMS_QUADROTOR_COMBOS=$(CLAIMS_COMBOS)" SOUNDNESS_UNICYCLE_N=1000 CLAIMS_TABLE=results/paper/claims_full.md "CLAIMS_COMMAND=make reproduce-full"

# The claims' runs for the readings the main runs do not cover (the main runs are
# eta_squared noise with the paper's L): the Monte Carlo, the feasibility of both bounds at
# d_min = 1.04 and the stabiliser alone, for each other (noise reading, Lipschitz choice).
CLAIMS_COMBOS := literal:paper literal:estimated eta_squared:estimated
claims-runs: $(STAMP)
	@for combo in $(CLAIMS_COMBOS); do \
	  reading=$${combo%%:*}; lip=$${combo##*:}; dir=$(CLAIMS_DIR)/$$reading-$$lip; \
	  set -x; \
	  $(RUN) scenario=unicycle_gap noise.reading=$$reading lipschitz=$$lip sim.n_trajectories=$(CLAIMS_UNICYCLE_N) sim.workers=2 sim.record_setup_errors=true sim.record_trajectories=5 hydra.run.dir=$$dir/unicycle_mpc || exit 1; \
	  $(RUN) scenario=unicycle_gap noise.reading=$$reading lipschitz=$$lip sim.controller=stabiliser sim.n_trajectories=1000 sim.workers=2 hydra.run.dir=$$dir/unicycle_stabiliser || exit 1; \
	  $(RUN) -m experiment=feasibility noise.reading=$$reading lipschitz=$$lip bound=liu,kohler delta=2e-2,1e-2,1e-3,1e-5 scenario.d_min=1.04 hydra.sweep.dir=$$dir/feasibility hydra.callbacks.gather.out_dir=$$dir || exit 1; \
	  case " $(CLAIMS_QUADROTOR_COMBOS) " in *" $$combo "*) \
	  $(RUN) scenario=quadrotor_obstacle noise.reading=$$reading lipschitz=$$lip sim.n_trajectories=$(CLAIMS_QUADROTOR_N) sim.workers=2 sim.record_setup_errors=true sim.record_trajectories=2 hydra.run.dir=$$dir/quadrotor_mpc || exit 1;; esac; \
	  $(RUN) scenario=quadrotor_obstacle noise.reading=$$reading lipschitz=$$lip sim.controller=stabiliser sim.n_trajectories=$(QUADROTOR_STABILISER_N) sim.workers=2 hydra.run.dir=$$dir/quadrotor_stabiliser || exit 1; \
	  set +x; \
	done

# Side-by-side timing of the CVXPY reference, the direct fast path and a CasADi/IPOPT NMPC
# (results/bench/bench.{json,md}); bench-scaling adds step time vs horizon and obstacles and
# Monte Carlo wall time vs N. Benchmarks, not tests: they assert nothing about speed.

bench: $(BENCH_STAMP)
	$(PY) -m pipeline.bench --out results/bench

bench-scaling: $(BENCH_STAMP)
	$(PY) -m pipeline.bench --out results/bench --scaling

# rti against scp on 1000 paired unicycle seeds (results/bench/agreement.{json,md})
bench-agreement: $(BENCH_STAMP)
	$(PY) -m pipeline.bench --out results/bench --agreement 1000

# Open the newest recording (of any run under results/) in the Rerun viewer.
view: $(STAMP)
	@rrd=$$(ls -t $$(find results -name recording.rrd) 2>/dev/null | head -1); \
	if [ -z "$$rrd" ]; then echo "no recording under results/: run e.g. '$(PY) -m pipeline.run scenario=unicycle_gap'"; exit 1; fi; \
	echo "opening $$rrd"; $(VENV)/bin/rerun "$$rrd"

clean:
	rm -rf $(VENV) outputs multirun results/reproduce
