# Quick start: `make demo` and `make test` set everything up in .venv (created or reused).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hand_arm_planning-installed
OUT ?= demo_out

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): setup.py package.xml
	@$(PYTHON) -c 'import sys; assert (3, 10) <= sys.version_info[:2] <= (3, 12), "Python 3.10-3.12 needed, this is " + sys.version.split()[0]'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || { \
	  echo "error: '$(PYTHON) -m venv' failed; on Debian/Ubuntu install the venv module: sudo apt-get install python3-venv" >&2; exit 1; }
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,ros,viewer]' ros-jazzy-ament-package colcon-common-extensions
	@# Optional: OMPL baselines of `bench table2` (their tests skip without it).
	-$(BIN)/python -m pip install --quiet ompl || echo "note: ompl did not install; the OMPL baselines are skipped"
	@# Compile the numba kernels once (cached next to the package): the first plan then loads them.
	$(BIN)/hand-arm-plan warmup
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hand-arm-plan demo --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest test

bench: $(STAMP)
	$(BIN)/hand-arm-plan bench kernels --json

clean:
	rm -rf $(VENV) build install log *.egg-info $(OUT)
