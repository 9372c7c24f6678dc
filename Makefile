# suction: vacuum-grasp datasets, training and evaluation.
#
#   make dataset            generate the default preset (2.3 M examples, built-in meshes) into shards/default
#   make dataset PRESET=tiny OUT=/tmp/tiny ROWS=5000 MESHES=meshes/ycb
#   make verify OUT=shards/default
#   make stats  OUT=shards/default
#   make meshes             download the paper-like YCB list into meshes/ycb, export the built-ins to meshes/procedural
#   make test               formatting, lints and every test (sets up .venv with pyarrow first)
#   make bench              metric and end-to-end dataset benchmarks
#
# Variables are optional: PRESET (paper | default | tiny), MESHES (builtin or a folder),
# OUT (output folder, default shards/<preset>), ROWS (number of examples), THREADS.

SHELL    := /bin/bash
CARGO    ?= cargo
PYTHON   ?= python3
VENV     := .venv
PY       := $(VENV)/bin/python
SUCTION  := target/release/suction
PRESET   ?= default
OUT      ?= shards/$(PRESET)

GEN_ARGS := --preset $(PRESET) --out $(OUT) \
            $(if $(MESHES),--meshes $(MESHES)) $(if $(ROWS),--examples $(ROWS)) $(if $(THREADS),--threads $(THREADS))

.PHONY: build dataset verify stats meshes venv test lint bench bench-metric bench-dataset clean

build:
	$(CARGO) build --release -p suction-cli

dataset: build
	$(SUCTION) generate $(GEN_ARGS)

verify: build
	$(SUCTION) verify --out $(OUT)

stats: build
	$(SUCTION) stats --out $(OUT)

meshes: build
	$(SUCTION) meshes fetch-ycb --dest meshes/ycb
	$(SUCTION) meshes export meshes/procedural

# The project's Python: pyarrow (integration tests read the shards with it), numpy, pandas.
$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt

venv: $(PY)

lint:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings

test: venv lint
	SUCTION_PYTHON=$(abspath $(PY)) $(CARGO) nextest run --workspace --no-fail-fast

bench: bench-metric bench-dataset

bench-metric:
	$(CARGO) bench -p suction-grasp --bench metric

bench-dataset:
	$(CARGO) bench -p suction-dataset --bench dataset

clean:
	$(CARGO) clean
