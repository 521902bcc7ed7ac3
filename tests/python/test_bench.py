"""`make bench` (tools/bench/run_all.py) calls every benchmark's ``run(json_out)`` alike."""

import inspect
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "tools" / "bench"


@pytest.fixture(scope="module")
def benches():
    sys.path.insert(0, str(BENCH))
    try:
        import run_all

        yield {name: __import__(name) for name in run_all.BENCHES}
    finally:
        sys.path.remove(str(BENCH))


def test_every_benchmark_takes_the_json_flag_run_all_passes(benches):
    for name, module in benches.items():
        first = next(iter(inspect.signature(module.run).parameters.values()))
        assert first.name == "json_out" and first.default is False, name


def test_plant_benchmark_prints_its_row_as_json(benches, capsys):
    (row,) = benches["bench_plant"].run(True, runs=1, seconds=0.2)
    printed = json.loads(capsys.readouterr().out)
    assert printed[0]["kernel"] == "plant_loop" and printed[0]["peer"] == "real time"
    assert row["ratio"] == pytest.approx(row["sim_s"] / row["wall_s"]) and row["ratio"] > 0
