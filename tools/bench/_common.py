"""Shared plumbing of the benchmarks: medians of repeated runs and the printed table."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any


def median_time(fn: Callable[[], object], repeats: int = 5) -> tuple[float, object]:
    """Median wall time of ``fn`` over ``repeats`` calls (after one warm-up), and its result."""
    result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def row(kernel: str, rmis_s: float, peer: str, peer_s: float, **extra: Any) -> dict[str, Any]:
    """One benchmark row; ``ratio`` is how many times faster rmis is than its peer."""
    return {
        "kernel": kernel,
        "rmis_s": rmis_s,
        "peer": peer,
        "peer_s": peer_s,
        "ratio": peer_s / rmis_s,
        **extra,
    }


def print_rows(rows: list[dict[str, Any]], json_out: bool) -> None:
    if json_out:
        print(json.dumps(rows, indent=2))
        return
    print("kernel, rmis_s, peer_s, ratio, peer, notes")
    for r in rows:
        notes = "; ".join(
            f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in r.items()
            if k not in {"kernel", "rmis_s", "peer_s", "ratio", "peer"}
        )
        print(
            f"{r['kernel']}, {r['rmis_s']:.4g}, {r['peer_s']:.4g}, {r['ratio']:.1f}x, "
            f"{r['peer']}, {notes}"
        )


def parse_args(argv: Sequence[str] | None, description: str) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.add_argument("--repeats", type=int, default=5, help="timed runs per case (median)")
    return p.parse_args(argv)
