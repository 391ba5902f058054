# Hybrid machine tool stack: one-command setup, tests, demo and benchmarks.
# Every target installs what it needs first; a second run skips what is done.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
VENV_STAMP := $(VENV)/.installed
REQUIREMENTS := requirements/ros.txt requirements/python.txt requirements/constraints.txt \
                tools/setup_venv.sh tools/patch_venv_cmake.py
RUN := source tools/env.sh &&

.PHONY: setup venv build lint test demo bench clean distclean

setup: build

venv: $(VENV_STAMP)

$(VENV_STAMP): $(REQUIREMENTS)
	@PYTHON=$(PYTHON) tools/setup_venv.sh
	@touch $@

build: $(VENV_STAMP)
	@tools/build_workspace.sh

lint: $(VENV_STAMP)
	@tools/lint.sh

test: build lint
	@$(RUN) python -m pytest

# make demo PROGRAM=examples/programs/pocket.ngc runs a part program instead of the paper's job.
demo: build
	@$(RUN) python -m hybrid_mt_bringup.demo $(if $(PROGRAM),--program $(PROGRAM))

bench: build
	@$(RUN) python -m hybrid_mt_bringup.bench

clean:
	rm -rf build install log out

distclean: clean
	rm -rf $(VENV)
