# The two commands of the README do all set-up on a fresh machine:
#   make demo   — venv + install + vo-run (klt, then hybrid) on the embedded synthetic drive
#   make test   — venv + install + the test suite (fast subset; `make test-all` includes slow tests)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test test-all bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e .
	$(BIN)/python -c "import torch, cv2, gtsam, evo, pycolmap"
	touch $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/vo-run --frontend klt --out runs/demo --overwrite
	MPLBACKEND=Agg $(BIN)/vo-run --frontend hybrid --out runs/demo_hybrid --overwrite
	@echo "outputs: runs/demo (klt) and runs/demo_hybrid (the shipped networks): trajectory.kitti, trajectory.tum, trajectory.png, summary.json"

test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

test-all: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m ""

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do MPLBACKEND=Agg $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs
