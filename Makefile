# deep-l2s: every target sets itself up (.venv) first, so a fresh clone needs no other step.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TORCH  ?= torch==2.13.0
export PYOPENGL_PLATFORM ?= egl

OBJECT ?= mouse
METHOD ?= para
PRESET ?= fast
SIZE   ?= full
WORKERS ?= 2
N      ?= 16
URDF   ?=

.PHONY: setup test lint synth train eval render demo paper-table bench bench-fk bench-synth bench-train bench-infer clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH)"
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: bench-fk bench-synth bench-train bench-infer

train: $(STAMP)
	$(PY) -m train --object $(OBJECT) --method $(METHOD) --preset $(PRESET)

eval: $(STAMP)
	$(PY) -m infer eval --object $(OBJECT) --preset $(PRESET)

# The main job: a small mouse data set, baseline, para and seq (fast preset), the report.
demo: $(STAMP)
	$(PY) -m synth all --object mouse --size small --workers $(WORKERS)
	$(PY) -m train --object mouse --method baseline --preset fast
	$(PY) -m train --object mouse --method para --preset fast
	$(PY) -m train --object mouse --method seq --preset fast
	$(PY) -m infer eval --object mouse --preset fast
	@echo "report: reports/mouse/report.md"

# The paper's protocol on the synthetic benchmark: data, five methods per object, eval, RESULTS.md.
# CPU default: fast preset and the "table" sizes (about an hour on 2 cores); PRESET=paper uses the paper's sizes.
TABLE_SIZE ?= $(if $(filter paper,$(PRESET)),full,table)
TABLE_ARGS ?=  # e.g. --resume --redo seq eval: reuse finished steps, run those again
paper-table: $(STAMP)
	$(PY) -m bench.paper_table --preset $(PRESET) --size $(TABLE_SIZE) --workers $(WORKERS) $(TABLE_ARGS)

bench-train: $(STAMP)
	$(PY) -m bench.train

bench-infer: $(STAMP)
	$(PY) -m bench.infer

synth: $(STAMP)
	$(PY) -m synth all --object $(OBJECT) --size $(SIZE) --workers $(WORKERS)

render: $(STAMP)
	@test -n "$(URDF)" || { echo "usage: make render URDF=path/to/robot.urdf [N=16]"; exit 2; }
	$(PY) -m synth render $(URDF) --n $(N)

bench-fk: $(STAMP)
	$(PY) -m bench.fk

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

bench-synth: $(STAMP)
	$(PY) -m bench.synth
