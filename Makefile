# hhi-ml — every target installs what it needs into .venv first.
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
HHI := $(BIN)/hhi-ml
ARGS ?=

.DEFAULT_GOAL := help
.PHONY: help install run smoke test bench simulate label describe study sweep retrain ui optuna-ui clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-10s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml requirements.lock
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	# torch first and pinned, so nothing can pull a CUDA build. Nothing is byte-compiled while it
	# is installed (pip compiles one file after another); all of it is compiled at the end, on
	# every core.
	$(BIN)/pip install -q --no-compile torch==2.13.0
	# The lock pins the whole tree (pip freeze): nothing to resolve (--no-deps); pip check proves it
	# complete. uv (pinned) installs it in parallel (≈ 5 s against pip's 45 s); torch is left out
	# of uv's list, since uv would fetch PyPI's CUDA build instead of this machine's CPU wheel.
	# Where uv cannot reach the index, pip installs the same list.
	$(BIN)/pip install -q --no-compile uv==0.13.15
	@grep -v '^torch==' requirements.lock > $(VENV)/requirements-uv.txt
	UV_NATIVE_TLS=1 $(BIN)/uv pip install -q --no-deps --python $(BIN)/python -r $(VENV)/requirements-uv.txt \
		|| $(BIN)/pip install -q --no-compile --no-deps -r requirements.lock
	$(BIN)/pip install -q --no-compile --no-deps -e .
	$(BIN)/pip check
	# Compiled ahead, since a machine may set PYTHONDONTWRITEBYTECODE (this one does), and then every
	# process would compile torch, scipy and Lightning again on import (4 s each). Some packages
	# ship files that are not Python 3.11 (templates, tests), which compileall reports: not an error.
	# Left out, never imported: the packages' own test suites (39 s -> 28 s) and PyOpenGL (MuJoCo's
	# renderer's; nothing here renders), 2 877 of the 16 000 modules.
	@$(BIN)/python -m compileall -q -j 0 -x '/tests?/|/OpenGL/' $(VENV)/lib > /dev/null || true
	@touch $@

install: $(STAMP) ## create .venv and install the pinned dependencies

run: $(STAMP) ## the main job on the default cohort: simulate, label, describe, then the study's quick profile
	@start=$$(date +%s%N); \
	$(HHI) simulate && $(HHI) label && $(HHI) describe && \
	ms=$$(( ($$(date +%s%N) - start) / 1000000 )) && echo "make run: cohort simulated, labelled and described in $$((ms / 1000)).$$(printf %03d $$((ms % 1000))) s" && \
	$(HHI) study profile=quick experiment=all $(ARGS) && \
	ms=$$(( ($$(date +%s%N) - start) / 1000000 )) && echo "make run: $$((ms / 1000)).$$(printf %03d $$((ms % 1000))) s in all; report: experiments/quick-mlp-trial/report.md"

SMOKE := data/smoke
SMOKE_STORE := tracking.uri=sqlite:///$(CURDIR)/experiments/smoke/mlflow.db tracking.artifacts=$(CURDIR)/experiments/smoke/mlartifacts
smoke: $(STAMP) ## a first look in under a minute: the tiny cohort simulated, labelled, a decoder trained, scored and run
	@start=$$(date +%s); set -e; \
	$(HHI) simulate cohort=tiny dataset.dir=$(SMOKE) && $(HHI) label dataset.dir=$(SMOKE) && \
	$(HHI) train dataset.dir=$(SMOKE) model=mlp model.max_epochs=40 $(SMOKE_STORE) | tee experiments/smoke.log && \
	run=$$(sed -n 's/^run_id=//p' experiments/smoke.log) && \
	$(HHI) eval model=$$run dataset.dir=$(SMOKE) data.participant=P02 $(SMOKE_STORE) && \
	$(HHI) predict model=$$run dataset.dir=$(SMOKE) out=$(SMOKE)/predictions.parquet $(SMOKE_STORE) && \
	echo "make smoke: done in $$(( $$(date +%s) - start )) s (data in $(SMOKE), runs in experiments/smoke)"

simulate: $(STAMP) ## hhi-ml simulate (ARGS="seed=1 cohort.participants=3")
	$(HHI) simulate $(ARGS)

label: $(STAMP) ## hhi-ml label
	$(HHI) label $(ARGS)

describe: $(STAMP) ## hhi-ml describe
	$(HHI) describe $(ARGS)

study: $(STAMP) ## the full study (Q0, Q0-1, Q1, Q2) on the default cohort; ARGS="experiment=q2" etc.
	@test -f data/sim/dataset.json || { $(HHI) simulate && $(HHI) label; }
	$(HHI) study profile=full experiment=all $(ARGS)

sweep: $(STAMP) ## an Optuna sweep of the decoder's hyperparameters (resumable; ARGS="sweep.n_trials=40")
	@test -f data/sim/dataset.json || { $(HHI) simulate && $(HHI) label; }
	$(HHI) sweep $(ARGS)

retrain: $(STAMP) ## retrain new or changed participants, promote the better (ARGS="dataset.dir=… tracking.uri=…")
	$(HHI) retrain $(ARGS)

# One worker more than there are cores: the end-to-end tests wait on their subprocesses, servers
# and sockets, and the third worker runs meanwhile (2 cores: 474 s against 509 s of pytest, the
# same 878 tests passing). A test file stays on one worker, so its module fixtures (a tiny study,
# a server) are built once. ARGS="-n 0 tests/models" runs a part in this process.
TEST_WORKERS ?= $(shell echo $$(( $$(nproc 2>/dev/null || echo 2) + 1 )))
test: $(STAMP) ## the test suite (what CI runs)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile $(ARGS)

bench: $(STAMP) ## benchmarks, printing measured numbers
	$(BIN)/python -m hhi_ml.bench $(ARGS)

ui: $(STAMP) ## the MLflow UI on the project's store at http://127.0.0.1:5000 (it prints the runs table's address)
	@$(BIN)/python -c 'from hhi_ml.tracking.runs import runs_table_url as u; print("runs table:", u("sqlite:///$(CURDIR)/experiments/mlflow.db", "hhi-ml"))'
	$(BIN)/mlflow ui --backend-store-uri sqlite:///$(CURDIR)/experiments/mlflow.db --host 127.0.0.1 --port 5000

optuna-ui: $(STAMP) ## optuna-dashboard on the sweep store (experiments/optuna.db) at http://127.0.0.1:8080
	$(BIN)/optuna-dashboard sqlite:///$(CURDIR)/experiments/optuna.db --host 127.0.0.1 --port 8080

clean: ## remove generated data and experiments (keeps .venv)
	rm -rf data/sim data/smoke experiments/hydra experiments/smoke experiments/smoke.log
