# Set-up and entry points. `make demo` and `make test` create .venv when it is missing.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench train experiments install clean

$(BIN)/python:
	$(shell command -v $(PYTHON) >/dev/null 2>&1 && echo $(PYTHON) || echo python3) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/skysim run configs/scenarios/demo.toml --compare --out runs/demo --record runs/demo/run.rrd

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/skysim bench --drones 1,10,50 --seconds 20
	$(BIN)/python -m epds.bench --seeds 10
	$(BIN)/python -m epds.bench --model data/models/default --reservation-only --seeds 10
	$(BIN)/python -m skysim.operation.bench --seeds 8
	$(BIN)/python -m epds.ecp.bench --drones 50
	@d=$$(mktemp -d) && $(BIN)/epds experiments --quick --quiet --out $$d/quick | tail -n 1 \
		| sed 's/^/experiments --quick from nothing (its own campaign included): /' && rm -rf $$d

train: $(STAMP)
	$(BIN)/skysim dataset --config configs/campaign.toml --out runs/campaign --quiet
	$(BIN)/epds train --dataset runs/campaign --out data/models/default --seed 0

experiments: $(STAMP)
	$(BIN)/epds experiments --out results

clean:
	rm -rf runs results .pytest_cache
