# The two commands a new user runs: `make demo` and `make test`. Both set themselves up.
VENV    ?= .venv
PY      := $(VENV)/bin/python
CTEST_BUILD := build/ctest
JOBS    ?= $(shell nproc)
OUT     ?= out/demo

.PHONY: setup demo test test-cpp test-python lint bench table1 clean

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

bench: setup
	$(PY) -m pip -q --disable-pip-version-check install -e ".[bench]" --no-build-isolation
	$(PY) tools/bench/run_all.py

table1: setup
	$(VENV)/bin/rmis table1 --seeds 3 --out out/table1

clean:
	rm -rf build $(OUT)
