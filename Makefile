# Quickstart targets. `make demo` sets everything up and runs the main job; `make test` runs the
# tests (and sets up first where needed). The virtual environment lives in .venv/.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# torch first, pinned to the CPU wheel this machine provides; every other torch range is then
# already satisfied (see README, "Installing").
TORCH ?= torch==2.13.0

.PHONY: setup demo test test-all bench docs lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH)"
	$(BIN)/python -m pip install --quiet -e ".[all,ray,dev,docs]"
	touch $(STAMP)

# The main job: the paper's agent, TD3 on SimpleRoom-v0 observing the latent ALONE (no pole
# position) of the bundled range VAE that carries the pole (trained with small obstacles
# weighted in its likelihood); short CPU budget; evaluated beside the random and pole-blind
# reference agents; writes the learning curve.
MAIN_STEPS ?= 60000
MAIN_ENCODER ?= range-vae-simple-k16-small-objects-x20
demo: $(STAMP)
	$(BIN)/lidar-nav train --env SimpleRoom-v0 --obs latent --encoder $(MAIN_ENCODER) \
		--steps $(MAIN_STEPS) --seed 0 --run-dir outputs/main-job

test: $(STAMP)
	$(BIN)/python -m pytest

test-all: $(STAMP)
	$(BIN)/python -m pytest -m ""

bench: $(STAMP)
	$(BIN)/python speed/throughput.py

# The documentation site from docs/ (mkdocs.yml) into site/; warnings are errors.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) build dist site *.egg-info
