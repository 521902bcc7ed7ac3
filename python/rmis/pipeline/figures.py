"""The figures of ``rmis localize``, written beside ``result.json`` (the seed paper's style):

* ``force_map.png`` — the force map with the centroids and force-map outlines, actual outlines
  dashed (Fig. 4(a-6), (b-2));
* ``edge_scan_paths.png`` — the edge-scan paths over the map with the edge points (Fig. 5(a-1));
* ``edge_profiles.png`` — each path's force profile with its sigmoid and edge point
  (Fig. 5(b-1));
* ``outline.png`` — estimated against actual outlines with the false positive and negative
  regions and the overall metrics (Fig. 7(a-4)).

The edge figures are left out when no tumour was found (nothing was scanned), the outline figure
when there is neither an actual nor an estimated outline. The drawing is ``rmis.report``'s; this
module only picks what a localisation run shows.
"""

from __future__ import annotations

from pathlib import Path

from rmis.report.palpation import (
    plot_edge_profiles,
    plot_edge_scan_paths,
    plot_outline_comparison,
    plot_tumour_map,
)

from .results import LocalizeResult

__all__ = ["FIGURES", "write_figures"]

#: File names by key of :func:`write_figures`' result.
FIGURES = {
    "force_map": "force_map.png",
    "edge_scan_paths": "edge_scan_paths.png",
    "edge_profiles": "edge_profiles.png",
    "outline": "outline.png",
}


def write_figures(out_dir: str | Path, result: LocalizeResult) -> dict[str, Path]:
    """Write the figures of ``result`` into ``out_dir``; returns ``{key: path}`` for those
    written (keys of :data:`FIGURES`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    truth = list(result.actual_outlines) or None
    files: dict[str, Path] = {}
    title = f"{result.phantom}: force map"
    files["force_map"] = plot_tumour_map(
        out / FIGURES["force_map"], result.force_map, result.search, truth=truth, title=title
    )
    scans = result.edge_scans
    if scans is not None and len(scans.edges):
        files["edge_scan_paths"] = plot_edge_scan_paths(
            out / FIGURES["edge_scan_paths"],
            result.force_map,
            scans.plan,
            result.search,
            scans.edges,
            truth=truth,
        )
        labels = [f"T{p.tumour} path {p.index}" for p in scans.plan.paths]
        files["edge_profiles"] = plot_edge_profiles(
            out / FIGURES["edge_profiles"], scans.profiles, scans.edges, labels=labels
        )
    estimated = [t.outline for t in result.tumours]
    if truth or estimated:
        centroid = None
        if len(result.tumours) == 1:
            centroid = result.tumours[0].centroid
        edges = [e for e in result.edges if e.accepted] if result.edges else None
        files["outline"] = plot_outline_comparison(
            out / FIGURES["outline"],
            truth or [],
            estimated,
            edges=edges or None,
            centroid=centroid,
            metrics=result.metrics if truth and estimated else None,
            title=f"{result.phantom}, {result.paths} paths",
        )
    return {k: Path(v) for k, v in files.items()}
