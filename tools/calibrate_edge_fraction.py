"""Calibrate the edge rule of rmis.pipeline (``edge_fraction``) on a phantom of known outline.

    python tools/calibrate_edge_fraction.py [PHANTOM] [--paths 16] [--seeds 3] [--json]

Runs ``localize`` on PHANTOM (default ``examples/phantoms/calibration-disc.yaml``) with the
pipeline's defaults and, for every accepted edge-scan profile, finds the fraction q of the
fitted sigmoid's step (counted from the path's outer end) at which the actual outline is
crossed: with the fit c + A / (1 + exp(-(L - m) / w)) and the actual crossing L_a on the path,
q = 1 / (1 + exp((L_a - m) / w)). The median over paths and seeds is the calibrated
``edge_fraction``; q = 0.5 would be the sigmoid's midpoint (the seed paper's rule).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon

from rmis.palpation import SweepPath
from rmis.pipeline import localize

DEFAULT = Path(__file__).resolve().parents[1] / "examples" / "phantoms" / "calibration-disc.yaml"


def crossing(path: SweepPath, outlines: Sequence[Polygon]) -> float:
    """The path coordinate where the path's line crosses an actual outline, nearest its middle."""
    a = path.origin - 20e-3 * path.axis
    b = path.origin + 40e-3 * path.axis
    best = math.nan
    for o in outlines:
        for pt in shapely.get_coordinates(LineString([a, b]).intersection(o.exterior)):
            length = float((pt - path.origin) @ path.axis)
            if not math.isfinite(best) or abs(length - path.crossing) < abs(best - path.crossing):
                best = length
    return best


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("phantom", nargs="?", default=str(DEFAULT))
    ap.add_argument("--paths", type=int, default=16)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    qs, per_seed = [], []
    for seed in range(args.seeds):
        r = localize(args.phantom, args.paths, seed=seed, figures=False)
        if r.edge_scans is None:
            raise SystemExit(f"{args.phantom}: no tumour found on seed {seed} ({r.reason})")
        q_seed = []
        for e, p in zip(r.edges, r.edge_scans.plan.paths, strict=True):
            if not e.accepted or e.fit is None or e.fit.params is None:
                continue
            _, _, m, w = e.fit.params
            la = crossing(p, r.actual_outlines)
            if math.isfinite(la):
                q_seed.append(1.0 / (1.0 + math.exp((la - m) / w)))
        qs += q_seed
        per_seed.append({"seed": seed, "iou": r.metrics.iou, "median_q": float(np.median(q_seed))})
    q = np.array(qs)
    out = {
        "phantom": args.phantom,
        "paths": args.paths,
        "profiles": len(q),
        "edge_fraction": float(np.median(q)),
        "q_quartiles": [float(np.percentile(q, 25)), float(np.percentile(q, 75))],
        "seeds": per_seed,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"{len(q)} profiles: calibrated edge_fraction = {out['edge_fraction']:.3f} "
            f"(quartiles {out['q_quartiles'][0]:.3f} … {out['q_quartiles'][1]:.3f})"
        )
        for s in per_seed:
            print(
                f"  seed {s['seed']}: median q {s['median_q']:.3f}, IoU at the current "
                f"default {s['iou']:.3f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
