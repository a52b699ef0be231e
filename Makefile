# Two entry points for a fresh machine: `make demo` (the main job) and `make test`.
# Both create the virtual environment .venv on first use and install the exact versions of
# requirements.lock (hash-checked), then jigsawbot itself without resolving anything.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
STAMP_RAY := $(VENV)/.installed-ray
UV ?= uv

$(STAMP): pyproject.toml requirements.lock
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r requirements.lock
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

# Ray is optional: only `sweep --ray` and its one test use it.
$(STAMP_RAY): $(STAMP) requirements-ray.lock
	$(BIN)/pip install --quiet --require-hashes --no-deps -r requirements-ray.lock
	touch $(STAMP_RAY)

.PHONY: install demo demo-puzzle test test-all lock
install: $(STAMP)

demo: $(STAMP)
	$(BIN)/jigsawbot assemble --seed 1 --out out/assembly --video

# A whole 3x3 puzzle scattered on the table, assembled piece by piece, with its video and
# the force history of the first insertion into an L-shaped pocket (slot 1,1).
# `make demo-puzzle CUT=irregular` (or varied-tabs, wavy, irregular+varied-tabs+wavy)
# shows another cut style.
CUT ?= regular
demo-puzzle: $(STAMP)
	$(BIN)/jigsawbot assemble --grid 3x3 --cut $(CUT) --seed 0 --out out/puzzle --video
	$(BIN)/jigsawbot forces out/puzzle --piece 1,1

test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q

test-all: $(STAMP_RAY)
	$(BIN)/python -m pytest -q

# Remake the lock files from pyproject.toml (needs uv: `pip install uv`), with the dev and gym
# extras (gymnasium is small and pure Python), for Python 3.11 on
# Linux: one version of each package, with the hashes of all its wheels (any CPU). The Ray
# lock is constrained by the main one, so the packages they share have the same versions.
lock:
	$(UV) pip compile pyproject.toml --extra dev --extra gym --python-version 3.11 --python-platform linux --generate-hashes \
		-c lock-constraints.txt -o requirements.lock --quiet
	$(UV) pip compile pyproject.toml --extra dev --extra gym --extra ray --python-version 3.11 --python-platform linux --generate-hashes \
		-c lock-constraints.txt -c requirements.lock -o requirements-ray.lock --quiet
