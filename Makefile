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
PACKAGE_DIR ?=
# The skeleton of synth/train/eval/track/demo: a built-in OBJECT, or any URDF (data/, runs/ and reports/ use its robot name).
SKEL   := $(if $(URDF),$(URDF),$(OBJECT))
PKG    := $(if $(PACKAGE_DIR),--package-dir $(PACKAGE_DIR))

.PHONY: setup test lint synth train eval detection track render demo paper-table bench bench-fk bench-synth bench-train bench-infer bench-fullframe clean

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
	$(PY) -m train --object $(SKEL) $(PKG) --method $(METHOD) --preset $(PRESET)

eval: $(STAMP)
	$(PY) -m infer eval --object $(SKEL) $(PKG) --preset $(PRESET)

# Single-frame detection that says "absent" (built-in objects): full frames with and without the object,
# the learned centre detector, then the verifier of its proposals for the object's para run, then each pose run's
# re-centring and its second look at refused frames chosen on detect_val and recentre_val; the estimator (infer,
# track) finds them beside the run.
# About 36 minutes for the mouse on 2 cores (31 on a fresh clone before the second looks, about 5 more).
# Each object's detector and verifier settings are its section of train/detection.yaml, as bench-fullframe trains them;
# DETECT_ARGS and VERIFIER_ARGS (key=value) go on top, VERIFIER_STEPS sets the verifier's steps.
DETECT_FRAMES ?= $(if $(filter mouse,$(OBJECT)),6000,2000)
DETECT_VAL ?= 900
RECENTRE_VAL ?= 2700
DETECT_STEPS ?= 6000
DETECT_ARGS ?=
VERIFIER_STEPS ?=
VERIFIER_ARGS ?=
detection: $(STAMP)
	@test -z "$(URDF)" || { echo "make detection: built-in objects only (OBJECT=mouse, fish or hand)"; exit 2; }; \
	test -f runs/$(OBJECT)/para-fast/meta.json || { echo "make detection: no runs/$(OBJECT)/para-fast; train it first (make train METHOD=para)"; exit 2; }; \
	for split in detect_train detect_val recentre_val; do n=$(DETECT_FRAMES); test $$split = detect_val && n=$(DETECT_VAL); \
	  test $$split = recentre_val && n=$(RECENTRE_VAL); \
	  $(PY) -m synth --object $(OBJECT) --split $$split --n $$n --out data/$(OBJECT)/$$split --workers $(WORKERS) --quiet \
	    full_frame=true frames.absent=0.2 frames.partial=0.1 shard_size=50 || exit 1; done; \
	$(PY) -m train.detector --object $(OBJECT) --data data --runs runs --steps $(DETECT_STEPS) --quiet $(DETECT_ARGS) && \
	$(PY) -m train.verifier --run runs/$(OBJECT)/para-fast --detector runs/$(OBJECT)/detector-fast --data data $(if $(VERIFIER_STEPS),--steps $(VERIFIER_STEPS)) --quiet $(VERIFIER_ARGS) && \
	for m in para seq; do test ! -f runs/$(OBJECT)/$$m-fast/meta.json || for step in recentre provisional; do \
	  $(PY) -m infer $$step --run runs/$(OBJECT)/$$m-fast --split data/$(OBJECT)/detect_val data/$(OBJECT)/recentre_val || exit 1; done; done

# The main job: a small data set (mouse, or URDF=...), baseline, para and seq (fast preset), the report, ONNX.
demo: $(STAMP)
	$(PY) -m synth all --object $(SKEL) $(PKG) --size small --workers $(WORKERS)
	$(PY) -m train --object $(SKEL) $(PKG) --method baseline --preset fast
	$(PY) -m train --object $(SKEL) $(PKG) --method para --preset fast
	$(PY) -m train --object $(SKEL) $(PKG) --method seq --preset fast
	$(PY) -m infer eval --object $(SKEL) $(PKG) --preset fast
	$(PY) -m infer export --object $(SKEL) $(PKG) --method seq --preset fast

# The paper's protocol on the synthetic benchmark: data, five methods per object, eval, RESULTS.md.
# CPU default: fast preset and the "table" sizes (about an hour on 2 cores); PRESET=paper uses the paper's sizes.
TABLE_SIZE ?= $(if $(filter paper,$(PRESET)),full,table)
TABLE_ARGS ?=  # e.g. --resume --redo seq eval: reuse finished steps, run those again; --seeds 1 2 --resume: more seeds
paper-table: $(STAMP)
	$(PY) -m bench.paper_table --preset $(PRESET) --size $(TABLE_SIZE) --workers $(WORKERS) $(TABLE_ARGS)

bench-train: $(STAMP)
	$(PY) -m bench.train

bench-infer: $(STAMP)
	$(PY) -m bench.infer

synth: $(STAMP)
	$(PY) -m synth all --object $(SKEL) $(PKG) --size $(SIZE) --workers $(WORKERS)

render: $(STAMP)
	@test -n "$(URDF)" || { echo "usage: make render URDF=path/to/robot.urdf [N=16]"; exit 2; }
	$(PY) -m synth render $(URDF) $(PKG) --n $(N)

# Pose through a short recording: one synth sequence (a lab arena, the object walking, turning, leaving for
# a stretch; a controlled walk for skeletons without an arena), written as .npy and as a RealSense .bag:
# reports/<name>/track/{npy,bag}/recording.{h5,csv,mp4} + recording_summary.png.
# RUN defaults to runs/<name>/seq-fast, else para-fast, trained first (synth small + train para) when neither exists.
RUN    ?=
TRACK_FRAMES ?= 150
track: $(STAMP)
	@name=$$($(PY) -c "import sys, skeletons; print(skeletons.load(sys.argv[1], package_dirs=tuple(sys.argv[2:])).name)" $(SKEL) $(PACKAGE_DIR)) || exit 1; \
	run=$(if $(RUN),$(RUN),$$(ls -d runs/$$name/seq-fast runs/$$name/para-fast 2>/dev/null | head -1)); out=reports/$$name/track; \
	if [ -z "$$run" ] || [ ! -f $$run/meta.json ]; then \
	  test -z "$(RUN)" || { echo "RUN=$(RUN): no trained run there"; exit 2; }; \
	  $(PY) -m synth all --object $(SKEL) $(PKG) --size small --workers $(WORKERS) && \
	  $(PY) -m train --object $(SKEL) $(PKG) --method para --preset fast || exit 1; run=runs/$$name/para-fast; fi; \
	$(PY) -m infer.readers.synthetic $$out/input --object $(SKEL) $(PKG) --frames $(TRACK_FRAMES) \
	  --absent $$(( $(TRACK_FRAMES) / 2 )),$$(( $(TRACK_FRAMES) * 2 / 3 )) --formats npy,bag && \
	$(PY) -m infer track $$out/input/recording.npy --run $$run --intrinsics $$(cat $$out/input/intrinsics.txt) --out $$out/npy --nwb && \
	$(PY) -m infer track $$out/input/recording.bag --run $$run --out $$out/bag && ls -l $$out/npy $$out/bag

bench-fk: $(STAMP)
	$(PY) -m bench.fk

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache

bench-synth: $(STAMP)
	$(PY) -m bench.synth

# Full frames and recordings (issue figures): data with arenas, para + seq per object, detection, tracking,
# the "Full frames and tracking" section of RESULTS.md (about an hour on 2 cores; FULLFRAME_ARGS=--resume reuses steps).
FULLFRAME_ARGS ?=
bench-fullframe: $(STAMP)
	$(PY) -m bench.fullframe --workers $(WORKERS) $(FULLFRAME_ARGS)
	$(PY) -m bench.seq_start
