# The two commands of the README: `make report` (the default) and `make test`.
# Both build the environment from environment.lock first if it is missing or stale.
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := report
.DELETE_ON_ERROR:

# The interpreter the environment is built with: PYTHON=... if given; else the one of an
# existing .venv; else the first supported one found on PATH.
SUPPORTED := 3.11 3.12 3.13
VENV ?= .venv
ifeq ($(origin PYTHON),command line)
else ifeq ($(origin PYTHON),environment)
else
PYTHON := $(shell p=$$(readlink -f $(VENV)/bin/python 2>/dev/null || true); [ -x "$$p" ] && "$$p" -c '' 2>/dev/null && echo "$$p" || \
	for p in $(foreach v,$(SUPPORTED),python$(v)) python3; do \
	"$$p" -c 'import sys; sys.exit(sys.version_info[:2] not in [(3, 11), (3, 12), (3, 13)])' \
	2>/dev/null && command -v "$$p" && break; done | head -1)
endif
# The environment is built for one Python version: another PYTHON rebuilds it.
PYVER := $(shell $(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)
PY := $(VENV)/bin/python
ENV_STAMP := $(VENV)/.installed-$(PYVER)
# Step 4 (the numba kernels) has its own stamp: if it fails, the next make repeats it alone
# instead of rebuilding the environment.
KERNELS_STAMP := $(VENV)/.kernels-$(PYVER)
PACKAGES = $(shell grep -c '^[A-Za-z0-9_.-]*==' environment.lock)
# pip prints a line for every find-links folder it skips on this machine; hide only those.
PIP_QUIET := { grep -v 'is ignored: it is neither a file nor a directory' || true; }
# uv's lines, shortened: its summary lines kept as progress, its line per installed package
# and downloads dropped, anything else (an error) shown as it is.
UV_LINES := awk '/^ [+-] /{next} /^Using Python /{next} /^ *Download(ing|ed) /{next} /^(Resolved|Prepared|Installed|Uninstalled|Audited|Bytecode) /{print "[env]   " $$0; fflush(); next} {print; fflush()}'
RUN ?=
# make report KEEP_GOING=1: after a failure every independent execution still runs.
# make report EXECUTION_TIMEOUT=S: each execution's deadline in seconds (default: from the last
# build's time of that execution; see python -m armlib.pipeline --help).
KEEP_GOING ?=
EXECUTION_TIMEOUT ?=

.PHONY: report test test-fast lint lock lab explore view view-web clean bench env check python-check

env: $(KERNELS_STAMP)

# The interpreter must exist, run and be a supported version: checked before anything is built
# (an order-only prerequisite: it never makes the environment stale).
python-check:
	@test -n "$(PYTHON)" || { echo "error: no supported Python found (need one of $(SUPPORTED): python3.11, python3.12 or python3.13 on PATH, or PYTHON=/path/to/python)"; exit 2; }
	@out=$$($(PYTHON) -c '' 2>&1) || { why=$$(printf '%s\n' "$$out" | grep -m1 . || true); \
	    have=$$(printf '%s\n' "$$out" | awk '/exists in these Python versions/ {getline; print $$1; exit}'); \
	    echo "error: PYTHON=$(PYTHON) does not run ($${why:-no output}); choose a Python 3.11-3.13 that runs, e.g. PYENV_VERSION=$${have:-3.13.0} or PYTHON=/path/to/python3.13"; exit 2; }
	@$(PYTHON) -c 'import sys; v = "%d.%d" % sys.version_info[:2]; sys.exit(0 if v in "$(SUPPORTED)".split() else "error: $(PYTHON) is Python " + v + "; supported: $(SUPPORTED) (set PYTHON=...)")'

$(ENV_STAMP): environment.lock pyproject.toml tools/uv.lock.txt | python-check
	@echo "[env] building $(VENV) with $$($(PYTHON) -c 'import sys; print(sys.executable, sys.version.split()[0])')"
	@rm -rf $(VENV)
	@$(PYTHON) -m venv $(VENV)
	@echo "[env] 1/4 installing $(PACKAGES) pinned packages from environment.lock (uv, with hashes; about a minute)"
	@$(VENV)/bin/pip install --quiet --require-hashes --no-deps -r tools/uv.lock.txt 2>&1 | $(PIP_QUIET)
	@$(VENV)/bin/uv pip install --python $(PY) --system-certs --link-mode copy \
	    --compile-bytecode --require-hashes --no-deps -r environment.lock 2>&1 | $(UV_LINES)
	@echo "[env] 2/4 installing armlib from the checkout (editable)"
	@$(VENV)/bin/uv pip install --quiet --python $(PY) --system-certs --no-deps --no-build-isolation -e . 2>&1
	@$(PY) -m pip check >/dev/null
	@echo "[env] 3/4 registering the Jupyter kernel 'Python (armlib)'"
	@$(PY) tools/install_kernel.py >/dev/null
	@$(VENV)/bin/rerun analytics disable >/dev/null 2>&1 || true
	@touch $@

# The kernels are compiled on a problem built in tools/warm_kernels.py, never on params/: bad
# parameters cannot fail the environment's build (make report reports them in one line).
$(KERNELS_STAMP): $(ENV_STAMP)
	@echo "[env] 4/4 compiling the numba kernels once (cached for every later run; about two minutes)"
	@$(PY) tools/warm_kernels.py
	@touch $@
	@echo "[env] ready: $(VENV)"

report: $(KERNELS_STAMP)
	@$(PY) -m armlib.pipeline report $(if $(SCHEDULER),--scheduler $(SCHEDULER),) \
	    $(if $(KEEP_GOING),--keep-going,) $(if $(EXECUTION_TIMEOUT),--execution-timeout $(EXECUTION_TIMEOUT),)

check: $(KERNELS_STAMP)
	@$(PY) -m armlib.pipeline check

# Two pytest-xdist workers (make test, make test-fast; the groups are in tests/conftest.py).
XDIST := -n 2 --dist loadgroup

# make test: the whole suite on two xdist workers, each integration module on one of them
# and the session's tiny build shared (tests/conftest.py).
test: $(KERNELS_STAMP) lint
	@$(PY) -m pytest -q $(XDIST)

# The unit tests but the slow ones (pytest -m slow: fresh interpreters, property searches, the
# symbolic derivation, published benchmarks; make test runs them): the edit-run loop, seconds.
test-fast: $(KERNELS_STAMP)
	@$(PY) -m pytest -q $(XDIST) -m "not slow" tests/unit

lint: $(KERNELS_STAMP)
	@$(VENV)/bin/ruff check armlib tests tools notebooks bench

bench: $(KERNELS_STAMP)
	@$(PY) bench/bench.py $(if $(DAPPER),--dapper-path $(DAPPER),)
	@$(PY) bench/cluster.py

lab: $(KERNELS_STAMP)
	@$(PY) tools/lab.py

# The explorer (notebooks/explore.py) served by Voila on 127.0.0.1 (PORT=..., default 8866).
explore: $(KERNELS_STAMP)
	@$(PY) tools/explore.py

view: $(KERNELS_STAMP)
	@$(PY) tools/view.py native "$(RUN)"

view-web: $(KERNELS_STAMP)
	@$(PY) tools/view.py web "$(RUN)"

# Re-resolve the direct dependencies of pyproject.toml into environment.lock (needs PyPI): one
# universal lock with markers for every supported Python, the current pins kept where they fit.
lock:
	@$(PYTHON) -m venv .lock-venv
	@.lock-venv/bin/pip install --quiet --require-hashes --no-deps -r tools/uv.lock.txt 2>&1 | $(PIP_QUIET)
	@.lock-venv/bin/uv pip compile --quiet --generate-hashes --universal --python-version 3.11 \
	    --all-extras --no-header pyproject.toml -o environment.lock
	@rm -rf .lock-venv
	@echo "[lock] environment.lock: $$(grep -c '==' environment.lock) packages"

clean:
	rm -rf reports
