# datacur developer commands. Every target installs what it needs into a fresh .venv.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   := demo

.PHONY: install demo test test-torch lint format bench browser clean

install: $(STAMP)

# datacur is byte-compiled as a wheel install would be: an editable install leaves that to the first
# import, which writes nothing where PYTHONDONTWRITEBYTECODE is set (common in containers, and here).
$(STAMP): pyproject.toml
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/python -m compileall -q datacur
	touch $(STAMP)

# The main job on an embedded default: synthesize a dataset, index, filter, weights, report.
demo: install
	rm -rf $(DEMO)
	$(BIN)/datacur synth $(DEMO)/data --routes 40 --seed 0
	$(BIN)/datacur index $(DEMO)/data -o $(DEMO)/raw.parquet
	$(BIN)/datacur filter $(DEMO)/raw.parquet -o $(DEMO)/filtered.parquet
	$(BIN)/datacur weights $(DEMO)/filtered.parquet -o $(DEMO)/weights.json
	$(BIN)/datacur report $(DEMO)/raw.parquet --compare $(DEMO)/filtered.parquet -o $(DEMO)/report.html
	@echo "demo outputs in $(DEMO)/: raw.parquet filtered.parquet weights.json report.html"

# Headless Chromium for the report's browser test (Debian package); the test skips, saying why, if absent.
browser:
	@command -v chromium >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq chromium >/dev/null) \
		|| echo "chromium could not be installed; the browser test will be skipped"

# One test process per core (pytest-xdist), idle ones taking tests from busy ones: 213 s against 382 s
# in one process on this repository's 2-core machine (`pytest -n auto --dist worksteal` against plain
# `pytest`, one run each in the same hour). `pytest tests/test_x.py` alone runs in one process.
test: install browser
	$(BIN)/python -m pytest -n auto --dist worksteal

# The torch integration tests (tests/test_torch.py: DataLoader workers, 2-process gloo DDP) in their
# own venv: torch is too heavy for `make test` (docs/training.md has the measured install time).
TORCH_VENV := .venv-torch
TORCH      ?= torch==2.13.0
test-torch:
	test -x $(TORCH_VENV)/bin/python || $(PYTHON) -m venv $(TORCH_VENV)
	$(TORCH_VENV)/bin/pip install -q '$(TORCH)'
	$(TORCH_VENV)/bin/pip install -q -e '.[dev,torch]'
	$(TORCH_VENV)/bin/python -m pytest tests/test_torch.py

lint: install
	$(BIN)/ruff check datacur tests bench
	$(BIN)/ruff format --check datacur tests bench
	$(BIN)/mypy

format: install
	$(BIN)/ruff format datacur tests bench
	$(BIN)/ruff check --fix datacur tests bench

# Benchmarks against their yardsticks (docs/performance.md); e.g. make bench BENCH_ARGS="--frames 500000 --no-baseline --only index"
BENCH_ARGS ?=
bench: install
	$(BIN)/python bench/run.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) $(TORCH_VENV) $(DEMO) bench/out .pytest_cache .ruff_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
