# The two commands of the README: `make report` (the default) and `make test`.
# Both build the environment from environment.lock first if it is missing or stale.
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := report
.DELETE_ON_ERROR:

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
ENV_STAMP := $(VENV)/.installed
# pip prints a line for every find-links folder it skips on this machine; hide only those.
QUIET := grep -v 'is ignored: it is neither a file nor a directory' || true
RUN ?=
UV_VERSION := 0.13.14

.PHONY: report test lint lock lab view view-web clean bench env check

env: $(ENV_STAMP)

$(ENV_STAMP): environment.lock pyproject.toml
	@echo "[env] building $(VENV) from environment.lock (about a minute, once)"
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "Python 3.11 is required, found " + sys.version' 
	@rm -rf $(VENV)
	@$(PYTHON) -m venv $(VENV)
	@$(VENV)/bin/pip install --quiet --require-hashes --no-deps -r environment.lock 2>&1 | { $(QUIET); }
	@$(VENV)/bin/pip install --quiet --no-deps --no-build-isolation -e . 2>&1 | { $(QUIET); }
	@$(PY) tools/install_kernel.py >/dev/null
	@$(VENV)/bin/rerun analytics disable >/dev/null 2>&1 || true
	@$(PY) -m pip check >/dev/null
	@touch $@
	@echo "[env] ready: $(VENV)"

report: $(ENV_STAMP)
	@$(PY) -m armlib.pipeline report

check: $(ENV_STAMP)
	@$(PY) -m armlib.pipeline check

test: $(ENV_STAMP) lint
	@$(PY) -m pytest -q

lint: $(ENV_STAMP)
	@$(VENV)/bin/ruff check armlib tests tools notebooks $(wildcard bench)

bench: $(ENV_STAMP)
	@$(PY) bench/bench.py

lab: $(ENV_STAMP)
	@$(VENV)/bin/jupyter lab --notebook-dir=notebooks

view: $(ENV_STAMP)
	@test -n "$(RUN)" || { echo "usage: make view RUN=<run>, one of: $$(ls reports/runs 2>/dev/null | tr '\n' ' ')"; exit 2; }
	@test -f reports/runs/$(RUN)/recording.rrd || { echo "no recording reports/runs/$(RUN)/recording.rrd: run make report first"; exit 2; }
	@$(VENV)/bin/rerun reports/runs/$(RUN)/recording.rrd

# The web viewer on this machine only (Ctrl-C stops it); open the printed address.
view-web: $(ENV_STAMP)
	@test -f reports/runs/$(RUN)/recording.rrd || { echo "usage: make view-web RUN=<run> (after make report)"; exit 2; }
	@echo "open http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy&renderer=webgl"
	@RERUN_ANALYTICS=0 $(VENV)/bin/rerun reports/runs/$(RUN)/recording.rrd --web-viewer \
	    --bind 127.0.0.1 --web-viewer-port 9090 --port 9876 --renderer webgl

# Re-resolve the direct dependencies of pyproject.toml into environment.lock (needs PyPI).
lock:
	@$(PYTHON) -m venv .lock-venv && .lock-venv/bin/pip install --quiet uv==$(UV_VERSION) 2>&1 | { $(QUIET); }
	@.lock-venv/bin/uv pip compile --quiet --generate-hashes --universal --python-version 3.11 \
	    --all-extras --no-header pyproject.toml -o environment.lock
	@rm -rf .lock-venv
	@echo "[lock] environment.lock: $$(grep -c '==' environment.lock) packages"

clean:
	rm -rf reports
