PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
RUN_STAMP := $(VENV)/.run-installed
TEST_STAMP := $(VENV)/.test-installed

.PHONY: run test browser redis bench clean

# Browser tests drive Debian's Chromium (Playwright with executable_path: no download).
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

# uv installs in seconds what pip takes half a minute for; it is pinned like any dependency.
UV := $(BIN)/uv --quiet
# Python writes each module's bytecode on its first import (uv does not compile the whole
# venv at install, which took 8 s), so it must be allowed to: where the environment says
# not to, every process the suite starts would compile the same sources again.
unexport PYTHONDONTWRITEBYTECODE

# numba compiles the contact kernel into its cache once, here, rather than in every process
# that first needs it at the same time (the suite starts dozens).
COMPILE_KERNEL := $(BIN)/python -c "from rdw_core import contact_kernel, reach_kernel; \
	contact_kernel.compile_now(); reach_kernel.compile_now()"
# And the simulator's step, which only the checks and experiments run.
COMPILE_STEP := $(BIN)/python -c "from rdw_sim.engine import compile_now; compile_now()"

UV_VERSION := 0.13.14

# Without ensurepip's own copy of pip, which takes 3.5 s to unpack: the system's pip puts uv
# in the venv (pip's --python), or, where there is none, the venv's ensurepip does after all.
$(VENV)/bin/python:
	$(PYTHON) -m venv --without-pip $(VENV)

# Its own target, so a venv made before (or left half-made) still gets uv.
$(BIN)/uv: $(VENV)/bin/python
	$(PYTHON) -m pip --python $(BIN)/python install --quiet uv==$(UV_VERSION) || \
		{ $(BIN)/python -m ensurepip --default-pip && \
		  $(BIN)/python -m pip install --quiet uv==$(UV_VERSION); }

# The service alone needs only the package; the checks add the dev, experiment and cluster
# extras.
$(RUN_STAMP): pyproject.toml constraints.txt $(BIN)/uv
	$(UV) pip install --python $(BIN)/python -c constraints.txt -e .
	$(COMPILE_KERNEL)
	touch $(RUN_STAMP)

$(TEST_STAMP): pyproject.toml constraints.txt $(BIN)/uv
	$(UV) pip install --python $(BIN)/python -c constraints.txt -e '.[dev,experiments,cluster]'
	rm -f $(WARM)
	touch $(TEST_STAMP) $(RUN_STAMP)

# What a fresh install needs once more before the suite, done while mypy checks beside it
# (mypy's first run takes a core for 15 s): the kernels compiled into numba's cache, and the
# suite collected once, which imports every module it uses and writes their bytecode, so
# the workers that start together next read it rather than each compiling the same sources.
WARM := $(VENV)/.warm
WARM_UP = { { $(COMPILE_KERNEL) && $(COMPILE_STEP); } & kernel=$$!; \
	if $(BIN)/pytest --collect-only -q -p no:cacheprovider >$(VENV)/collected.txt; \
	then wait $$kernel && touch $(WARM); \
	else tail -40 $(VENV)/collected.txt; wait $$kernel; false; fi; }

run: $(RUN_STAMP)
	$(BIN)/fairwalk serve

browser: clients/web/node_modules/.installed
	@command -v chromium >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && \
		$(SUDO) DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; }

# The cluster tests start Debian's Redis server on loopback themselves.
redis:
	@command -v redis-server >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && \
		$(SUDO) DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends redis-server; }

# IWER (Meta's WebXR emulation runtime) for the emulated-headset test, pinned by the lock.
clients/web/node_modules/.installed: clients/web/package.json clients/web/package-lock.json
	@command -v npm >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && \
		$(SUDO) DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends npm; }
	npm ci --prefix clients/web --no-audit --no-fund --silent
	touch $@

test: $(TEST_STAMP) browser redis
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	# mypy checks beside the suite, whose workers mostly wait on sockets and clocks (six
	# keep two cores busier than four; worksteal evens out the long tests at the end): both
	# must pass, and neither waits for the other.
	@$(BIN)/mypy fairwalk rdw_core rdw_sim server clients experiments tests bench & mypy=$$!; \
		{ [ -f $(WARM) ] || $(WARM_UP); } && $(BIN)/pytest -n 6 --dist worksteal; tests=$$?; \
		wait $$mypy; types=$$?; \
		[ $$tests -eq 0 ] && [ $$types -eq 0 ] || { echo "make test: pytest $$tests, mypy $$types"; exit 1; }

bench: $(TEST_STAMP)
	$(BIN)/python bench/bench_core.py

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
