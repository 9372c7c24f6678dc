# suction: vacuum-grasp datasets, training and evaluation.
#
#   make dataset            generate the default preset (2.3 M examples, built-in meshes) into shards/default
#   make dataset PRESET=tiny OUT=/tmp/tiny ROWS=5000 MESHES=meshes/ycb
#   make dataset PRESET=paper MESHES=../shared/meshes/ycb OUT=shards/ycb-unseen HOLDOUT=1
#                           without the picking benchmark's half of the objects: a model trained on it
#                           has never seen what make bench-picking picks
#   make verify DATA=shards/default [QUICK=1]
#   make stats  DATA=shards/default
#   make meshes             download the paper-like YCB list into meshes/ycb, export the built-ins to meshes/procedural
#   make train              train the default preset on shards/default into runs/default,
#                           with the gradient-boosted trees mixed into its scores (TREES=0: the network alone)
#   make train PRESET=tiny DATA=shards/tiny OUT=runs/tiny
#   make evaluate MODEL=runs/ycb DATA=shards/ycb-seed7   a model and the baselines on every row of another dataset
#   make evaluate-fresh MODEL=runs/ycb-unseen   fresh object rows (the paper config, seed 19, 100,000 rows) of
#                           the YCB training half and of the benchmark half, and MODEL evaluated on each:
#                           the training targets on objects seen and never seen (the picking report cites them)
#   make sweep              architecture sweep + noise study on shards/default, report in reports/default (under 2 h)
#   make sweep PRESET=tiny DATA=shards/tiny OUT=/tmp/sweep
#   make test               formatting, lints and every test (sets up .venv with torch and pyarrow first):
#                           test-pipeline (torch-free crates; .venv with pyarrow only), then test-torch
#   make bench              metric, end-to-end dataset and model benchmarks
#   make build-torch        the `suction` binary with the trained-model scorer, as target/release/suction-torch
#                           (suction-torch plan --model RUN)
#   make plan-demo          a rendered level-1 scene planned with MODEL (or plane-fit) into plan-demo/
#   make bench-plan         planning time per step, median of 20 runs, each scorer (MODEL if it exists,
#                           also on a level-3 pile)
#   make bench-picking      simulated random picking, levels 1-6, every planner (Table 4), into reports/picking
#   make bench-picking LEVELS=1-3 EPISODES=5 OUT=/tmp/picking
#   make bench-ranking      how MODEL and the baselines rank the planner's own candidates in the
#                           benchmark's scenes (levels 1-6, 10 each), against their labels on the
#                           true scene, into OUT/ranking/index.md (OUT: reports/picking)
#   make tree-baseline DATA=shards/ycb TEST="shards/ycb-seed13 shards/ycb-seed14"
#                           the reference tree model (LightGBM on hand features, own venv .venv-trees)
#                           scored like `make evaluate`, for the table beside the CNN
#                           (CNN=DIR: also the CNN and a CNN + trees ensemble, from make evaluate's PREDICTIONS CSVs)
#
# Variables (all optional):
#   PRESET   paper | default | tiny (default: default)
#   DATA     the dataset a target reads: verify, stats, train, evaluate, sweep (default shards/<preset>)
#   OUT      the folder a target writes: the dataset (dataset), the run (train), the report (sweep),
#            the demo (plan-demo), the benchmark (bench-picking, bench-ranking); defaults shards/<preset>,
#            runs/<preset>, reports/<preset>, plan-demo, reports/picking
#   MESHES   builtin or a mesh folder (dataset)      ROWS     number of examples (dataset)
#   THREADS  worker threads (dataset, train)         QUICK=1  footers and hashes only (verify)
#   MODEL    the run folder evaluate, plan-demo, bench-plan, bench-picking, bench-ranking use (default runs/<preset>)
#   PREDICTIONS  a CSV of every scored row (evaluate)   TEST  the sets tree-baseline scores
#   LEVELS   clutter levels, e.g. 1-6 or 1,3,6 (bench-picking, bench-ranking)   EPISODES  per level and planner (bench-picking; scenes per level, bench-ranking)
#   YCB      the YCB mesh folder of levels 4-6 (bench-picking, bench-ranking; default meshes/ycb
#            when `make meshes` made it, else ../shared/meshes/ycb)
#   RESUME=1, DEVICE=cpu|cuda (train)                BENCH_DATASET_EXAMPLES (bench-dataset)
#   HOLDOUT=1  leave the picking benchmark's half of the objects out of the dataset (dataset)
#   OBJECTS  benchmark | training | all: the object half the picking scenes draw from (bench-picking,
#            bench-ranking; default benchmark)     PREMISE=0  keep objects no grasp can lift (bench-picking)
#   TREES=0  train the network alone, without the default preset's trees (train; RESUME=1 needs it too)
#   LIBTORCH=/path/to/libtorch uses your own libtorch instead of the venv's torch.

SHELL    := /bin/bash
CARGO    ?= cargo
PYTHON   ?= python3
VENV     := .venv
PY       := $(VENV)/bin/python
SUCTION  := target/release/suction
PRESET   ?= default
DATA     ?= shards/$(PRESET)
DATA_OUT := $(or $(OUT),shards/$(PRESET))
RUN_OUT  := $(or $(OUT),runs/$(PRESET))
SWEEP_OUT  := $(or $(OUT),reports/$(PRESET))

# Expanded by the shell when a recipe runs (after `venv` has made it).
TORCH_LIB := $$(echo $(abspath $(VENV))/lib/python3*/site-packages/torch/lib)

# glibc's malloc returns freed memory to the kernel after every large free and maps each
# allocation over its (dynamic) mmap threshold fresh, so libtorch's per-step activations were
# faulted in page by page: 20 % of a CPU training run went to page faults. Keeping freed
# memory (no trimming) and a fixed 32 MB mmap threshold take training from 722 to 867
# examples/s on 2 cores, with the same weights (docs/experiments.md, "Speed on the CPU").
MALLOC_ENV := MALLOC_TRIM_THRESHOLD_=4294967295 MALLOC_MMAP_THRESHOLD_=33554432

# libtorch for the `train` crate (tch): the venv's torch, or LIBTORCH if you set it.
ifdef LIBTORCH
  TORCH_ENV := $(MALLOC_ENV) LD_LIBRARY_PATH=$(LIBTORCH)/lib:$$LD_LIBRARY_PATH
else
  TORCH_ENV = $(MALLOC_ENV) LIBTORCH_USE_PYTORCH=1 PATH=$(abspath $(VENV)/bin):$$PATH LD_LIBRARY_PATH=$(TORCH_LIB):$$LD_LIBRARY_PATH
endif

GEN_ARGS := --preset $(PRESET) --out $(DATA_OUT) \
            $(if $(MESHES),--meshes $(MESHES)) $(if $(ROWS),--examples $(ROWS)) $(if $(THREADS),--threads $(THREADS)) \
            $(if $(filter 1,$(HOLDOUT)),--hold-out-benchmark)

.PHONY: venv-trees tree-baseline release build build-torch plan-demo bench-plan bench-picking bench-ranking build-eval dataset verify stats meshes venv venv-data train evaluate evaluate-fresh sweep test test-pipeline test-torch lint lint-pipeline bench bench-metric bench-dataset bench-train clean

build:
	$(CARGO) build --release -p suction-cli

# The release binaries in one cargo call: one feature resolution, so `make train`, `make sweep`
# and the benchmarks share one build of the crates below them (separate `-p` calls resolve
# features differently and rebuild arrow, parquet, parry and rapier for each).
release: venv
	$(TORCH_ENV) $(CARGO) build --release -p suction-cli -p suction-train -p suction-eval

# `suction` linked to libtorch, kept as target/release/suction-torch: `suction-torch plan
# --model RUN` scores with the trained CNN. Cargo writes both builds to target/release/suction,
# so every later `make build` or `make release` (make dataset, train, bench-picking, …) would
# put the torch-free one back there; the copy keeps this one. It needs the venv's torch at run
# time: run it through these targets or with TORCH_ENV's LD_LIBRARY_PATH.
SUCTION_TORCH := target/release/suction-torch
build-torch: venv
	$(TORCH_ENV) $(CARGO) build --release -p suction-cli --features torch
	cp -f $(SUCTION) $(SUCTION_TORCH).tmp && mv -f $(SUCTION_TORCH).tmp $(SUCTION_TORCH)

MODEL_RUN := $(or $(MODEL),runs/$(PRESET))
# A trained run, or an ensemble of runs (`suction-train ensemble`).
HAS_MODEL = $(or $(wildcard $(MODEL_RUN)/model.json),$(wildcard $(MODEL_RUN)/ensemble.json))
# The YCB meshes of picking levels 4–6: `make meshes`' download, else the shared copy.
YCB ?= $(if $(wildcard meshes/ycb),meshes/ycb,../shared/meshes/ycb)
PLAN_DIR  := $(or $(OUT),plan-demo)

plan-demo: build-torch
	$(TORCH_ENV) $(SUCTION_TORCH) scene generate --level 1 --seed 6 --out $(PLAN_DIR)/scene.json
	$(TORCH_ENV) $(SUCTION_TORCH) scene render $(PLAN_DIR)/scene.json --out $(PLAN_DIR)/scene
	$(TORCH_ENV) $(SUCTION_TORCH) plan --cloud $(PLAN_DIR)/scene/cloud.ply \
	  $(if $(HAS_MODEL),--model $(MODEL_RUN),--scorer plane-fit) \
	  --radius-mm 20 --out $(PLAN_DIR)/plan.json --png $(PLAN_DIR)/plan.png

# A level-1 scene (Kinect-like, about 26,000 points), 2,000 scored candidates, 20 runs per scorer;
# then the model on a level-3 pile of the same seed, where more drawn candidates are leaky.
bench-plan: build-torch
	for l in 1 3; do \
	  $(TORCH_ENV) $(SUCTION_TORCH) scene generate --level $$l --seed 6 --out target/bench-plan/level$$l.json || exit 1; \
	  $(TORCH_ENV) $(SUCTION_TORCH) scene render target/bench-plan/level$$l.json --out target/bench-plan/level$$l || exit 1; done
	for s in random plane-fit patch-metric; do \
	  $(TORCH_ENV) $(SUCTION_TORCH) plan --cloud target/bench-plan/level1/cloud.ply --scorer $$s --repeat 20 || exit 1; done
	if [ -n "$(HAS_MODEL)" ]; then \
	  for l in 1 3; do \
	    $(TORCH_ENV) $(SUCTION_TORCH) plan --cloud target/bench-plan/level$$l/cloud.ply --model $(MODEL_RUN) --device cpu --repeat 20 || exit 1; done; \
	else echo "no trained model at $(MODEL_RUN) (MODEL=...): model scoring skipped"; fi

build-eval: release

# Resumable: finished episodes are kept, the same command continues. Without a model at MODEL
# the CNN planners are left out (the report says so).
PICK_OUT := $(or $(OUT),reports/picking)
bench-picking: build-eval
	$(TORCH_ENV) target/release/suction-eval picking --levels $(or $(LEVELS),1-6) \
	  --episodes $(or $(EPISODES),20) --out $(PICK_OUT) --typical-meshes $(YCB) \
	  $(if $(OBJECTS),--objects $(OBJECTS)) $(if $(filter 0,$(PREMISE)),--no-premise) \
	  $$(if [ -n "$(HAS_MODEL)" ]; then echo --model $(MODEL_RUN); \
	     else echo "no trained model at $(MODEL_RUN) (MODEL=...): CNN planners left out" >&2; fi)

bench-ranking: build-eval
	@[ -n "$(HAS_MODEL)" ] || { echo "no trained model at $(MODEL_RUN): pass MODEL=RUN" >&2; exit 1; }
	$(TORCH_ENV) target/release/suction-eval ranking --levels $(or $(LEVELS),1-6) \
	  --scenes $(or $(EPISODES),10) --out $(PICK_OUT) --typical-meshes $(YCB) \
	  $(if $(OBJECTS),--objects $(OBJECTS)) --model $(MODEL_RUN) \
	  $(if $(ROBUST),--robust-labels-mm $(ROBUST))

dataset: build
	$(SUCTION) generate $(GEN_ARGS)

verify: build
	$(SUCTION) verify --data $(DATA) $(if $(QUICK),--quick)

stats: build
	$(SUCTION) stats --data $(DATA)

# The YCB meshes, the built-in shapes as OBJ files and 60 random primitives (the family the
# `scenes-mix` recipe is measured with; `suction meshes family --help`).
meshes: build
	$(SUCTION) meshes fetch-ycb --dest meshes/ycb
	$(SUCTION) meshes export meshes/procedural
	$(SUCTION) meshes family meshes/family --count 60 --seed 1

# The project's Python: torch (libtorch for tch), pyarrow (integration tests read the shards
# with it), numpy, pandas. About 5 GB, 2 minutes; torch's part one package at a time (.ci/pip-staged.py).
# Two steps, so the torch-free tests need only the small half (pyarrow, pandas).
$(VENV)/.data-installed: requirements-data.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-data.txt
	touch $@

$(VENV)/.installed: requirements.txt $(VENV)/.data-installed
	$(PYTHON) .ci/pip-staged.py $(PY) requirements.txt
	touch $@

venv-data: $(VENV)/.data-installed

venv: $(VENV)/.installed

# The tree baseline's environment, apart from the project's (it is a measurement tool).
.venv-trees/.installed: eval/tools/requirements-trees.txt
	test -x .venv-trees/bin/python || $(PYTHON) -m venv .venv-trees
	.venv-trees/bin/python -m pip install --quiet -r eval/tools/requirements-trees.txt
	touch $@

venv-trees: .venv-trees/.installed

tree-baseline: venv-trees
	.venv-trees/bin/python eval/tools/tree_baseline.py --train $(DATA) --test $(TEST) \
	  $(if $(ROWS),--rows $(ROWS)) $(if $(THREADS),--threads $(THREADS)) $(if $(OUT),--out $(OUT)) $(if $(CNN),--cnn $(CNN))

# The `default` preset fits gradient-boosted trees beside the network and mixes them into its
# scores: with them the model meets the training targets on fresh datasets (train/README.md,
# "Results"). TREES=0: the network alone.
train: release
	$(TORCH_ENV) target/release/suction-train train --preset $(PRESET) --data $(DATA) --out $(RUN_OUT) \
	  $(if $(RESUME),--resume) $(if $(DEVICE),--device $(DEVICE)) $(if $(THREADS),--threads $(THREADS)) \
	  $(if $(filter 0,$(TREES)),--no-trees)

evaluate: release
	$(TORCH_ENV) target/release/suction-train evaluate --model $(or $(MODEL),runs/$(PRESET)) --data $(DATA) --rows all --examples 0 \
	  $(if $(PREDICTIONS),--predictions $(PREDICTIONS))

# Fresh rows for a held-out model: the paper config with another seed, once of the training
# half of the YCB objects (seen) and once of the benchmark half (never seen). Generating is
# skipped when done; the evaluations land in MODEL as evaluation-fresh-*.json, where the
# picking and ranking reports find them.
FRESH_SEED ?= 19
FRESH_GEN := $(SUCTION) generate --preset paper --meshes $(YCB) --seed $(FRESH_SEED) --examples $(or $(ROWS),100000)
evaluate-fresh: release
	$(FRESH_GEN) --hold-out-benchmark --out shards/fresh-seen-s$(FRESH_SEED)
	$(FRESH_GEN) --benchmark-objects-only --out shards/fresh-unseen-s$(FRESH_SEED)
	for half in seen unseen; do \
	  $(TORCH_ENV) target/release/suction-train evaluate --model $(MODEL_RUN) --data shards/fresh-$$half-s$(FRESH_SEED) \
	    --rows all --examples 0 --out $(MODEL_RUN)/evaluation-fresh-$$half.json || exit 1; done

# Every member is trained, evaluated and skipped when done: run it again to resume.
sweep: build-eval
	$(TORCH_ENV) target/release/suction-eval sweep --preset $(PRESET) --data $(DATA) --out $(SWEEP_OUT)

# The torch-free crates are the workspace's default members: plain `cargo` commands build
# only them, and need no libtorch.
lint-pipeline:
	$(PYTHON) .ci/imports.py
	$(CARGO) fmt --all --check
	$(CARGO) clippy --all-targets -- -D warnings
	$(PYTHON) .ci/features.py

# The torch crates and `suction --features torch` in one cargo call each: one feature
# resolution, so the crates below them are built once for both (two calls rebuilt parry,
# rapier, grasp, plan and dataset for the second).
TORCH_PKGS := -p suction-train -p suction-eval -p suction-cli --features suction-cli/torch

lint: lint-pipeline venv
	$(TORCH_ENV) $(CARGO) clippy $(TORCH_PKGS) --all-targets -- -D warnings

test-pipeline: venv-data lint-pipeline
	SUCTION_PYTHON=$(abspath $(PY)) $(CARGO) nextest run --no-fail-fast

# suction-cli's integration tests ran in test-pipeline; here only its torch-built unit tests.
test-torch: venv lint
	$(TORCH_ENV) SUCTION_PYTHON=$(abspath $(PY)) $(CARGO) nextest run $(TORCH_PKGS) --no-fail-fast \
	  -E 'package(suction-train) | package(suction-eval) | (package(suction-cli) & kind(bin))'

test: test-pipeline test-torch

bench: bench-metric bench-dataset bench-train

bench-metric:
	$(CARGO) bench -p suction-grasp --bench metric

bench-dataset:
	$(CARGO) bench -p suction-dataset --bench dataset

bench-train: release
	$(TORCH_ENV) target/release/suction-train bench

clean:
	$(CARGO) clean
