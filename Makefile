# FLAIR reproduction: every command a researcher needs. See README.md.
#   make setup | test | book PROFILE=smoke|quick|paper | bench | data | lint | lock | clean
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PROFILE ?= quick
PYTHON_BOOT ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# stamps: the locked environment is built; this project is installed into it
ENVIRONMENT := $(VENV)/.environment
STAMP := $(VENV)/.installed
# Folder holding the CPU wheel of torch 2.13.0: scripts/fetch_torch.py looks here, then where pip is
# configured to look (on our machines, a local wheel folder), then in PyTorch's CPU wheel index, and
# keeps only a wheel with the lock's sha256.
TORCH_WHEEL_DIR ?= .cache/wheels
TORCH_WHEEL := torch==2.13.0+cpu
MATHJAX_VERSION := 3.2.2
MATHJAX_DIR := .cache/mathjax-$(MATHJAX_VERSION)

export MUJOCO_GL ?= egl
# RAY=auto|local|ADDRESS: independent trainings as Ray tasks (flair_lib/artifact/pipeline/ray_runner.py)
ifneq ($(RAY),)
export FLAIR_RAY := $(RAY)
endif
export PYTHONHASHSEED := 0
# The numeric kernels pinned to AVX2 in every process make starts, before any library loads them: the same
# numbers on any x86-64 machine (flair_lib/base/numerics.py; FLAIR_NUMERICS=native opts out)
$(foreach v,$(shell $(PYTHON_BOOT) flair_lib/base/numerics.py --make),$(eval export $(v)))

.PHONY: help setup test ray-check verify reproduce lint pytest notebooks book bench data lock lab fuzz clean

help:
	@echo "make book PROFILE=smoke|quick|paper  build book/_build/html, running the notebooks without current"
	@echo "                                     committed results (REUSE=0: run all)"
	@echo "make test                            lint + unit tests + every notebook at smoke + book + ray-check"
	@echo "make ray-check                       after the smoke book: Table 4's sweep on a local Ray cluster"
	@echo "make verify                          after make test: flair run --compare of every study at smoke"
	@echo "make reproduce PROFILE=quick         everything again from an empty cache, compared with results/"
	@echo "make setup                           build .venv from environment.lock"
	@echo "make bench                           speed benchmarks -> results/bench.json"
	@echo "make data PROFILE=...                regenerate the large datasets"
	@echo "make lock                            recompile environment.lock from requirements.in"
	@echo "make lab [LAB_PORT=8888]             JupyterLab on notebooks/ (FLAIR_PROFILE=smoke for seconds)"
	@echo "make fuzz                            every reader under hostile input, 400 examples a test"

setup: $(STAMP)

# The venv is rebuilt whenever a lock is newer than it. A change to pyproject.toml alone (a tool's settings, the
# package's data or entry points) only installs the project again: rebuilding the venv under running jobs
# (a paper run, a lane of notebooks) took their torch away mid-run.
$(ENVIRONMENT): environment.lock bootstrap.lock
	@echo ">> building $(VENV) from environment.lock"
	rm -rf $(VENV)
	$(PYTHON_BOOT) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --require-hashes -r bootstrap.lock
	$(PY) scripts/fetch_torch.py --lock environment.lock --dir $(TORCH_WHEEL_DIR) --requirement "$(TORCH_WHEEL)"
	# bytecode compiled once here: where PYTHONDONTWRITEBYTECODE is set, every process (each test worker,
	# kernel and lane) would otherwise compile every import again (measured: 16.5 s -> 4.9 s a process)
	$(VENV)/bin/uv pip sync --python $(PY) --require-hashes --compile-bytecode --find-links $(TORCH_WHEEL_DIR) \
	  environment.lock
	touch $(ENVIRONMENT)

$(STAMP): $(ENVIRONMENT) pyproject.toml
	$(VENV)/bin/uv pip install --python $(PY) --no-deps --no-build-isolation -e .
	touch $(STAMP)

# uv from PATH, else the one `make setup` put into the venv.
UV ?= $(shell command -v uv 2>/dev/null || echo $(VENV)/bin/uv)

lock:
	@mkdir -p $(TORCH_WHEEL_DIR)
	@ls $(TORCH_WHEEL_DIR)/torch-2.13.0+cpu-*.whl >/dev/null 2>&1 || \
	  $(PYTHON_BOOT) -m pip download -q --no-deps --only-binary=:all: "$(TORCH_WHEEL)" -d $(TORCH_WHEEL_DIR)
	$(UV) pip compile --python-version 3.11 --generate-hashes --find-links $(TORCH_WHEEL_DIR) \
	  requirements.in -o environment.lock

lint: $(STAMP)
	$(VENV)/bin/ruff check flair_lib tests scripts
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m flair_lib notebooks check

# unit tests on every core (pytest-xdist)
PYTEST_WORKERS ?= auto
pytest: $(STAMP)
	$(PY) -m pytest -q -n $(PYTEST_WORKERS)

# Offline MathJax for the book, from the npm registry, checked against its published integrity.
$(MATHJAX_DIR)/es5/tex-mml-chtml.js:
	$(PY) scripts/fetch_mathjax.py --version $(MATHJAX_VERSION) --out $(MATHJAX_DIR)

# Notebooks only load datasets; making them (training skills) is this explicit step.
notebooks: $(STAMP)
	$(PY) -m flair_lib data make --profile $(PROFILE)
	$(PY) -m flair_lib notebooks run --profile $(PROFILE)

# lanes of notebooks side by side (flair_lib/artifact/catalogue/lanes.py); 1: one after another, each on both cores
NOTEBOOK_JOBS ?= 2
REUSE ?= 1
# REUSE=1: a notebook whose executed copy is kept beside its current results (results/<profile>/, committed
# for quick and paper) is taken as it is; only the others run, after their data (flair_lib/artifact/publish/committed.py)
book: $(STAMP) $(MATHJAX_DIR)/es5/tex-mml-chtml.js
	$(PY) -m flair_lib notebooks run --profile $(PROFILE) --jobs $(NOTEBOOK_JOBS) --make-data \
	  $(if $(filter 1,$(REUSE)),--reuse,)
	$(PY) -m flair_lib book build --profile $(PROFILE) --mathjax $(MATHJAX_DIR)
	@echo ">> book: book/_build/html/index.html"

test: lint pytest
	$(MAKE) book PROFILE=smoke NOTEBOOK_JOBS=2 REUSE=0
	$(PY) -m flair_lib book check
	$(PY) -m flair_lib results check
	$(MAKE) ray-check

# Table 4's smoke sweep again as Ray tasks on a local 2-CPU cluster, every training from an empty cache (the
# smoke data sets copied in), its values compared one by one with the serial notebook's results/smoke file
RAY_CHECK_CACHE := .cache/ray-check
ray-check: $(STAMP)
	rm -rf $(RAY_CHECK_CACHE) && mkdir -p $(RAY_CHECK_CACHE)/data && cp -r "$${FLAIR_CACHE:-.cache/flair}/data/smoke" $(RAY_CHECK_CACHE)/data/
	FLAIR_CACHE=$(RAY_CHECK_CACHE) $(PY) -m flair_lib run table4_policy_metrics --profile smoke --ray local --compare

# every study again through `flair run`, compared value by value with the smoke notebooks' results
# (after `make test`; about 2.5 min: out of `make test` to keep it under 20 min)
# Every artefact trained again in an emptied cache of its own (.cache/reproduce-<profile>, not the one in
# use), every notebook with committed results re-run, each value compared with the committed one
reproduce: $(STAMP)
	$(PY) -m flair_lib results verify --all --profile $(PROFILE) --empty-cache .cache/reproduce-$(PROFILE) \
	  --jobs $(NOTEBOOK_JOBS)

verify: $(STAMP)
	$(PY) -m flair_lib run --all --profile smoke --compare --jobs 2

bench: $(STAMP)
	$(PY) -m flair_lib bench --out results/bench.json

data: $(STAMP)
	$(PY) -m flair_lib data make --profile $(PROFILE)

# the hostile-input suite with many more examples than `make test` runs (tests/test_hostile_input.py)
fuzz: $(STAMP)
	HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q -p no:cacheprovider tests/test_hostile_input.py

# JupyterLab on notebooks/ (localhost only); the notebooks read FLAIR_PROFILE, e.g. FLAIR_PROFILE=smoke make lab
LAB_PORT ?= 8888
lab: $(STAMP)
	$(PY) -m flair_lib lab --port $(LAB_PORT)

clean:
	rm -rf book/_build build
