# Two commands do all the set-up on a fresh clone with only Python ≥ 3.10 and pip:
#   make run    — the main job (creates .venv, installs, trains on the Iroko spec)
#   make test   — the test suite (creates .venv, installs, runs pytest)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
SPEC   ?= specs/iroko.yaml
EXTRAS ?= test,driving,rsl-rl,sweep,emu,mo,smarts,box2d

.PHONY: setup setup-all run test check clean

# `make run` and `make check` need the package alone (what `pip install metricwrap` gives);
# `make test` adds every extra (MuJoCo, highway-env, SMARTS, Ray, ...), minutes more to install.
setup: $(VENV)/.installed
setup-all: $(VENV)/.installed-extras

# torch first and pinned: an unpinned torch on a fresh venv pulls a multi-GB CUDA build.
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e .
	touch $@

$(VENV)/.installed-extras: $(VENV)/.installed
	$(BIN)/pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

run: setup
	$(BIN)/metricwrap train $(SPEC)

check: setup
	$(BIN)/metricwrap check specs/hopper.yaml

test: setup-all
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build dist *.egg-info
