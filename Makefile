# The two commands a new user runs: `make demo` and `make test`. Both set themselves up.
VENV    ?= .venv
PY      := $(VENV)/bin/python
CTEST_BUILD := build/ctest
JOBS    ?= $(shell nproc)
OUT     ?= out/demo
TYPECHECK := build/typecheck

.PHONY: setup demo test test-cpp test-python lint typecheck bench table1 clean

setup:
	@bash tools/setup.sh

demo: setup
	$(VENV)/bin/rmis localize kidney --paths 16 --out $(OUT)

test: setup test-cpp test-python lint

test-cpp:
	cmake -S . -B $(CTEST_BUILD) -G Ninja -DRMIS_BUILD_TESTS=ON -DRMIS_BUILD_PYTHON=OFF \
	      -DCMAKE_BUILD_TYPE=Release -DCMAKE_MAKE_PROGRAM=$(abspath $(VENV)/bin/ninja)
	cmake --build $(CTEST_BUILD) -j $(JOBS)
	ctest --test-dir $(CTEST_BUILD) --output-on-failure -j $(JOBS)

test-python:
	$(PY) -m pytest -q

lint:
	$(VENV)/bin/ruff check python tests tools
	$(VENV)/bin/ruff format --check python tests tools
	@$(MAKE) --no-print-directory typecheck

# mypy over python/rmis with the generated stubs of rmis._core. They are installed beside the
# extension (site-packages/rmis/_core/*.pyi), and mypy takes a package's modules from one folder
# only, so it checks a mirror of python/rmis (links) that holds the stubs too; its messages name
# the files in python/rmis.
typecheck:
	@rm -rf $(TYPECHECK) && mkdir -p $(TYPECHECK)/rmis
	@ln -s $(abspath python/rmis)/* $(TYPECHECK)/rmis/
	@ln -s "$$($(PY) -c 'import os, rmis._core as c; print(os.path.dirname(c.__file__))')/_core" \
	       $(TYPECHECK)/rmis/_core
	@echo "mypy python/rmis (with the rmis._core stubs)"
	@cd $(TYPECHECK) && $(abspath $(VENV))/bin/mypy --config-file $(abspath pyproject.toml) \
	       -p rmis > mypy.txt; rc=$$?; sed 's|^rmis/|python/rmis/|' mypy.txt; exit $$rc

bench: setup
	$(PY) -m pip -q --disable-pip-version-check install -e ".[bench]" --no-build-isolation
	$(PY) tools/bench/run_all.py

table1: setup
	$(VENV)/bin/rmis table1 --seeds 3 --out out/table1

clean:
	rm -rf build $(OUT)
