# The two commands of the README. Both create .venv on first use (Python 3.11), install the
# CPU build of torch first (an open range would pull a multi-GB CUDA build), then the project.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast test-py313 lint bench docs clean

$(BIN)/python:
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY) on PATH (or make PY=python3)"; exit 2; }
	$(PY) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install --upgrade pip >/dev/null
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e '.[dev,nsgym]'
	$(BIN)/pamcts warm  # what an agent runs, compiled into numba's disk cache once: nodes start in seconds
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pamcts demo --env cartpole --duration 30

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# Python 3.13: the package and its NS-Gym path in .venv313, without torch (no CPU build of torch for 3.13 is at
# hand and PyPI's is a multi-GB CUDA build; inference reads the stale Qs' .npz exports): NS-Gym without its
# torch-based requirements (the nsgym-core extra), then the NS-Gym, competition-entry and weights tests.
PY313 ?= $(or $(shell ls $$(pyenv root 2>/dev/null || echo $$HOME/.pyenv)/versions/3.13*/bin/python3.13 2>/dev/null | tail -1),$(shell command -v python3.13 2>/dev/null))
VENV313 := .venv313
STAMP313 := $(VENV313)/.installed

$(STAMP313): pyproject.toml
	@test -n "$(PY313)" || { echo "need python3.13 on PATH or under pyenv (or make test-py313 PY313=...)"; exit 2; }
	$(PY313) -m venv $(VENV313)
	$(VENV313)/bin/pip install --upgrade pip >/dev/null
	$(VENV313)/bin/pip install --no-deps ns-gym==1.0.12
	$(VENV313)/bin/pip install -e '.[nsgym-core]' 'pytest>=8' 'hypothesis>=6'
	touch $(STAMP313)

test-py313: $(STAMP313)
	@$(VENV313)/bin/python -c "import importlib.util as u, sys; sys.exit('torch is installed' if u.find_spec('torch') else 0)"
	$(VENV313)/bin/python -m pytest -q tests/e2e/test_nsgym.py tests/e2e/test_submission.py tests/unit/policies/test_weights.py

lint: $(STAMP)
	$(BIN)/ruff check .


bench: $(STAMP)
	$(BIN)/python benchmarks/run_core.py

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) $(VENV313) .pytest_cache build *.egg-info site
