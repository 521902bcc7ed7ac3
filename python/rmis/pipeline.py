"""The tumour-localisation pipeline (issue 5): FM-1 → FM-2 → TL-1 → TL-2 → metrics, executed by
the RCM impedance controller on the PyBullet plant.

:func:`localize` is ``rmis localize``: raster the phantom's surface at depth, map the measured
normal force, find the tumours (centroids and force-map outlines), sweep edge-scan paths across
each outline, fit the edge on every profile, close a spline through the edge points, and score
the outlines against the phantom's ground truth as the seed paper's Table I does. :func:`table1`
is ``rmis table1``: the built-in phantoms × {8, 16} paths over several seeds, beside the paper's
numbers. Both print nothing; a ``progress(stage, fraction)`` callback reports where they are.
docs/localize.md describes every option, ``result.json`` and the figures.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

import rmis
from rmis.metrics import OutlineMetrics, match_outlines, multi_outline_metrics, outline_metrics
from rmis.palpation._checks import choice, integer, non_negative, number, positive

__all__ = [
    "PAPER_TABLE1",
    "SURFACES",
    "LocalizeOptions",
    "LocalizeResult",
    "LocalizedTumour",
    "Table1Result",
    "Table1Row",
    "localize",
    "table1",
]

#: ``"ground-truth"``: the plant's own surface (until surface reconstruction lands);
#: ``"reconstructed"``: SR-1/SR-2's surface, not available yet.
SURFACES = ("ground-truth", "reconstructed")

Progress = Callable[[str, float], None]


# ============================================================================ options


@dataclass(frozen=True)
class LocalizeOptions:
    """Every setting of :func:`localize` (SI units), with the documented defaults.

    FM-1 (raster): ``depth`` indentation along the normal, ``spacing`` between raster lines,
    ``step`` between path points, ``margin`` the footprint is shrunk by, ``angle`` of the
    sweep direction. Execution: ``speed`` along raster paths, ``edge_speed`` along edge scans
    (``None``: ``speed``), ``travel_speed`` of the moves, ``bin_length`` of path averaged into
    one sample, ``dwell`` at each path's start, ``stiffness`` of the controller's admittance.
    Force map: ``map_method``, ``map_resolution``, ``mls_radius`` and ``max_gap`` (``None``:
    ``build_force_map``'s defaults, 4 mm and 1.25 mm on a 2 mm raster). FM-2: ``rule``,
    ``k``, ``range_fraction``, ``outline_level``, ``min_area``. TL-1: ``edge_depth``
    (``None``: ``depth``), ``inner``, ``outer``, ``direction``. TL-2: ``edge_method``,
    ``edge_fraction``, ``min_snr``, ``max_sigma``, ``outline_method``, ``min_edges``,
    ``confirm`` (drop detections with fewer than ``min_edges`` accepted edges).
    ``locate_at``: map samples and place edges at the probe point (``"probe"``) or at the
    surface point above it (``"surface"``). Output: ``figures``.
    """

    # FM-1
    depth: float = 3e-3
    spacing: float = 2e-3
    step: float = 0.5e-3
    margin: float = 2e-3
    angle: float = 0.0
    # execution
    speed: float = 1e-3
    edge_speed: float | None = None
    travel_speed: float = 10e-3
    bin_length: float = 0.1e-3
    dwell: float = 6.0
    stiffness: float = 2000.0
    # force map
    map_method: str = "linear"
    map_resolution: float = 0.25e-3
    mls_radius: float | None = None
    max_gap: float | None = None
    # FM-2
    rule: str = "robust"
    k: float = 4.0
    range_fraction: float = 0.2
    outline_level: float | None = 0.5
    min_area: float = 3e-6
    # TL-1
    edge_depth: float | None = None
    inner: float = 4e-3
    outer: float = 4e-3
    direction: str = "shortest"
    # TL-2
    edge_method: str = "sigmoid"
    edge_fraction: float = 0.43
    min_snr: float = 4.0
    max_sigma: float = 1e-3
    outline_method: str = "polar"
    min_edges: int = 4
    confirm: bool = True
    # where a sample or an edge is placed in the top view
    locate_at: str = "probe"
    # output
    figures: bool = True

    def __post_init__(self):
        from rmis.palpation import (
            EDGE_LOCATIONS,
            EDGE_METHODS,
            INTERPOLATION_METHODS,
            OUTLINE_METHODS,
        )
        from rmis.palpation.paths import EDGE_SCAN_DIRECTIONS
        from rmis.palpation.tumours import DETECTION_RULES

        for name in ("depth", "margin", "dwell", "k", "range_fraction", "min_area", "inner"):
            object.__setattr__(self, name, non_negative(getattr(self, name), name))
        for name in (
            "spacing",
            "step",
            "speed",
            "travel_speed",
            "bin_length",
            "stiffness",
            "map_resolution",
            "outer",
            "max_sigma",
        ):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        object.__setattr__(self, "angle", number(self.angle, "angle"))
        object.__setattr__(self, "min_snr", non_negative(self.min_snr, "min_snr"))
        for name in ("edge_speed", "edge_depth", "mls_radius", "max_gap"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, positive(v, name))
        if self.outline_level is not None:
            object.__setattr__(
                self, "outline_level", non_negative(self.outline_level, "outline_level")
            )
        ef = number(self.edge_fraction, "edge_fraction")
        if not 0 < ef < 1:
            raise ValueError(f"edge_fraction: must be in (0, 1), got {self.edge_fraction!r}")
        object.__setattr__(self, "min_edges", integer(self.min_edges, "min_edges", 4))
        choice(self.map_method, "map_method", INTERPOLATION_METHODS)
        choice(self.rule, "rule", DETECTION_RULES)
        choice(self.direction, "direction", EDGE_SCAN_DIRECTIONS)
        choice(self.edge_method, "edge_method", EDGE_METHODS)
        choice(self.outline_method, "outline_method", OUTLINE_METHODS)
        choice(self.locate_at, "locate_at", EDGE_LOCATIONS)
        for name in ("figures", "confirm"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be True or False, got {getattr(self, name)!r}")

    @classmethod
    def from_kwargs(cls, options: dict) -> LocalizeOptions:
        names = {f.name for f in fields(cls)}
        for key in options:
            if key not in names:
                raise ValueError(
                    f"{key}: unknown option of localize (options: {', '.join(sorted(names))})"
                )
        return cls(**options)

    def to_dict(self) -> dict:
        return asdict(self)


# ============================================================================ results


@dataclass(frozen=True, eq=False)
class LocalizedTumour:
    """One tumour as ``localize`` reports it (phantom frame, m).

    ``centroid`` (3,): the area centroid of the estimated outline, z on the surface there.
    ``outline`` (M, 2): the estimated outline, counter-clockwise, not closed. ``metrics``: its
    scores against the actual tumour it matches (``None`` when it matches none: a false
    detection). ``mode``: the FM-2 mean-shift centroid; ``force_map_outline`` the FM-2 outline.
    ``edges_accepted``/``edges_total``: edge points used / edge-scan paths across it.
    ``source``: ``"edges"`` (the TL-2 spline) or ``"force-map"`` (fewer than ``min_edges``
    accepted edges, so the FM-2 outline: with ``confirm=False``, or an unconfirmed detection).
    ``actual_index``: the matched ground-truth tumour (-1 for none).
    """

    centroid: np.ndarray
    outline: np.ndarray
    metrics: OutlineMetrics | None
    sign: int
    mode: np.ndarray
    force_map_outline: np.ndarray
    edges_accepted: int
    edges_total: int
    source: str
    actual_index: int

    def to_dict(self) -> dict:
        return {
            "centroid": [float(v) for v in self.centroid],
            "outline": [[float(x), float(y)] for x, y in self.outline],
            "metrics": None if self.metrics is None else self.metrics.to_dict(),
        }


@dataclass(frozen=True, eq=False)
class LocalizeResult:
    """What :func:`localize` found; :meth:`to_dict` is ``result.json`` (DESIGN.md).

    Beyond the JSON: the stages' values (``force_map``, ``search``, ``raster``, ``edge_scan``,
    ``edges``, ``profiles``), ``unconfirmed`` (FM-2 detections that their edge scans did not
    confirm, dropped from ``tumours``), ``options``, the written ``files`` and ``reason`` (why no
    tumour was found, else empty).
    """

    phantom: str
    paths: int
    seed: int
    surface: str
    metrics: OutlineMetrics
    tumours: tuple[LocalizedTumour, ...]
    surface_rmse_mm: float
    palpation_path_length_m: float
    robot_time_s: float
    wall_time_s: float
    version: str
    reason: str = ""
    unconfirmed: tuple[LocalizedTumour, ...] = ()
    options: LocalizeOptions | None = None
    force_map: object = None
    search: object = None
    raster: object = None
    edge_scan: object = None
    edges: tuple = ()
    profiles: tuple = ()
    actual_outlines: tuple = ()
    files: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "phantom": self.phantom,
            "paths": int(self.paths),
            "seed": int(self.seed),
            "metrics": self.metrics.to_dict(),
            "tumours": [t.to_dict() for t in self.tumours],
            "surface_rmse_mm": float(self.surface_rmse_mm),
            "palpation_path_length_m": float(self.palpation_path_length_m),
            "robot_time_s": float(self.robot_time_s),
            "wall_time_s": float(self.wall_time_s),
            "version": self.version,
            "surface": self.surface,
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)


# ============================================================================ stages


def _report(progress: Progress | None, stage: str, fraction: float) -> None:
    if progress is not None:
        progress(stage, float(min(max(fraction, 0.0), 1.0)))


def _plant_seeds(seed: int) -> tuple[int, int]:
    """Sensor seeds of the raster's plant and the edge scans' plant, derived from ``seed``."""
    a, b = np.random.SeedSequence(seed).generate_state(2)
    return int(a), int(b)


def _surface(phantom, surface: str):
    surface = choice(surface, "surface", SURFACES)
    if surface == "reconstructed":
        raise ValueError(
            "surface: 'reconstructed' is not available yet (surface reconstruction, SR-1/SR-2, "
            "is a later issue); use surface='ground-truth'"
        )
    return phantom.surface


@dataclass(frozen=True, eq=False)
class _Acquisition:
    """FM-1 and FM-2 of one phantom and seed (independent of the number of edge-scan paths)."""

    plan: object
    execution: object
    force_map: object
    search: object


def _execute(plan, phantom, surface, seed: int, speed: float, opts, progress, stage):
    from rmis.control import RcmImpedanceController
    from rmis.palpation.execute import execute_plan, palpation_params
    from rmis.plant import Plant, PlantConfig

    with Plant(phantom, PlantConfig(seed=seed)) as plant:
        ctrl = RcmImpedanceController.from_plant(plant, params=palpation_params(opts.stiffness))
        ex = execute_plan(
            plan,
            plant,
            ctrl,
            speed=speed,
            travel_speed=opts.travel_speed,
            bin_length=opts.bin_length,
            dwell=opts.dwell,
            surface=surface,
            progress=None if progress is None else (lambda f: progress(stage, f)),
        )
    if not ex.ok:
        raise RuntimeError(f"{stage}: the controller faulted ({ex.fault}): {ex.fault_reason}")
    return ex


def _acquire(phantom, surface, seed: int, opts: LocalizeOptions, progress) -> _Acquisition:
    from rmis.palpation import build_force_map, find_tumours, raster_paths

    _report(progress, "raster plan", 0.0)
    plan = raster_paths(
        surface,
        depth=opts.depth,
        spacing=opts.spacing,
        step=opts.step,
        margin=opts.margin,
        angle=opts.angle,
    )
    _report(progress, "raster plan", 1.0)
    raster_seed, _ = _plant_seeds(seed)
    ex = _execute(plan, phantom, surface, raster_seed, opts.speed, opts, progress, "raster sweep")
    _report(progress, "force map", 0.0)
    s = ex.samples()
    fm = build_force_map(
        s["positions"],
        s["force"],
        normals=s["normals"],
        depth=opts.depth if opts.locate_at == "surface" else 0.0,
        footprint=surface.footprint,
        resolution=opts.map_resolution,
        method=opts.map_method,
        radius=opts.mls_radius,
        max_gap=opts.max_gap,
        wrench=s["wrench"],
    )
    _report(progress, "force map", 1.0)
    _report(progress, "tumours", 0.0)
    search = find_tumours(
        fm,
        rule=opts.rule,
        k=opts.k,
        range_fraction=opts.range_fraction,
        min_area=opts.min_area,
        outline_level=opts.outline_level,
        surface=surface,
    )
    _report(progress, "tumours", 1.0)
    return _Acquisition(plan, ex, fm, search)


def _centroid3(surface, poly: Polygon) -> np.ndarray:
    c = poly.centroid
    h, _ = surface.height_normal(np.array([[c.x, c.y]]))
    return np.array([c.x, c.y, float(h[0])])


def _check_edge(e, sign: int):
    """Reject an accepted edge whose step runs the wrong way: across a stiff tumour's edge,
    inner → outer, the force falls (a soft one's rises)."""
    if e.accepted and e.fit.sign != -sign:
        return replace(e, accepted=False, reason="the step runs the wrong way for this tumour")
    return e


def _edge_stage(phantom, surface, acq, n_paths: int, seed: int, opts, progress):
    """TL-1 and TL-2: edge scans, edges, outlines. Returns (plan, execution, edges, profiles,
    per-tumour (outline (M, 2), accepted, total, source))."""
    from rmis.palpation import edge_scan_paths, locate_edges, spline_outline

    tumours = list(acq.search)
    _report(progress, "edge-scan plan", 0.0)
    plan = edge_scan_paths(
        surface,
        [t.outline for t in tumours],
        n_paths,
        centroids=[t.centroid for t in tumours],
        inner=opts.inner,
        outer=opts.outer,
        depth=opts.depth if opts.edge_depth is None else opts.edge_depth,
        step=opts.step,
        direction=opts.direction,
    )
    _report(progress, "edge-scan plan", 1.0)
    _, edge_seed = _plant_seeds(seed)
    speed = opts.edge_speed if opts.edge_speed is not None else opts.speed
    ex = _execute(plan, phantom, surface, edge_seed, speed, opts, progress, "edge-scan sweep")
    _report(progress, "edges", 0.0)
    profiles = ex.profiles()
    kw = dict(min_snr=opts.min_snr, max_sigma=opts.max_sigma)
    if opts.edge_method == "sigmoid":
        kw["edge_fraction"] = opts.edge_fraction
    edges = locate_edges(plan.paths, profiles, opts.edge_method, at=opts.locate_at, **kw)
    edges = tuple(
        _check_edge(e, tumours[p.tumour].sign) for e, p in zip(edges, plan.paths, strict=True)
    )
    outlines = []
    for ti, t in enumerate(tumours):
        mine = [e for e, p in zip(edges, plan.paths, strict=True) if p.tumour == ti]
        ok = [e for e in mine if e.accepted]
        outline, source = None, "force-map"
        if len(ok) >= opts.min_edges:
            try:
                so = spline_outline(
                    np.array([e.position[:2] for e in ok]),
                    t.centroid[:2],
                    method=opts.outline_method,
                )
                outline, source = so.vertices, "edges"
            except ValueError:
                outline = None
        if outline is None:
            outline = np.asarray(t.outline)
        outlines.append((outline, len(ok), len(mine), source))
    _report(progress, "edges", 1.0)
    return plan, ex, edges, profiles, outlines


def _score(actual, outlines, region):
    """Overall metrics (unions) and, per estimated outline, (metrics or None, actual index)."""
    est = [o for o, *_ in outlines]
    overall = multi_outline_metrics(actual, est, region)
    pairs = dict((j, i) for i, j in match_outlines(actual, est)) if actual and est else {}
    per = []
    for j, o in enumerate(est):
        if j in pairs:
            per.append((outline_metrics(actual[pairs[j]], o, region), pairs[j]))
        else:
            per.append((None, -1))
    return overall, per


def _ccw(vertices) -> np.ndarray:
    poly = orient(Polygon(np.asarray(vertices, dtype=float)), 1.0)
    return np.asarray(poly.exterior.coords)[:-1]


def _tumour(surface, t, outline_entry, metrics, actual_index) -> LocalizedTumour:
    o, n_ok, n_all, source = outline_entry
    return LocalizedTumour(
        centroid=_centroid3(surface, Polygon(o)),
        outline=o,
        metrics=metrics,
        sign=int(t.sign),
        mode=np.asarray(t.centroid),
        force_map_outline=np.asarray(t.outline),
        edges_accepted=n_ok,
        edges_total=n_all,
        source=source,
        actual_index=actual_index,
    )


def _localize(
    phantom, surface, surface_name: str, acq, n_paths, seed, opts, out_dir, progress, t_start
) -> LocalizeResult:
    actual = list(phantom.outlines())
    region = surface.footprint
    search = acq.search
    robot_time = acq.execution.duration
    length = acq.plan.sweep_length
    edge_plan = edge_ex = None
    edges, profiles = (), ()
    outlines = []
    if len(search):
        edge_plan, edge_ex, edges, profiles, outlines = _edge_stage(
            phantom, surface, acq, n_paths, seed, opts, progress
        )
        robot_time += edge_ex.duration
        length += edge_plan.sweep_length
    _report(progress, "metrics", 0.0)
    outlines = [(_ccw(o), *rest) for o, *rest in outlines]
    # A detection that its edge scans do not confirm (fewer than min_edges edges) is dropped,
    # unless confirm=False keeps it with its force-map outline.
    keep = [opts.confirm is False or src == "edges" for _, _, _, src in outlines]
    unconfirmed = [
        _tumour(surface, t, o, None, -1)
        for t, o, k in zip(search, outlines, keep, strict=True)
        if not k
    ]
    found = [(t, o) for t, o, k in zip(search, outlines, keep, strict=True) if k]
    overall, per = _score(actual, [o for _, o in found], region)
    tumours = [_tumour(surface, t, o, m, ai) for (t, o), (m, ai) in zip(found, per, strict=True)]
    reason = search.reason
    if len(search) and not tumours:
        reason = (
            f"none of the {len(search)} force-map detection(s) was confirmed by its edge scans "
            f"(fewer than {opts.min_edges} accepted edges)"
        )
    _report(progress, "metrics", 1.0)
    result = LocalizeResult(
        phantom=phantom.name,
        paths=n_paths,
        seed=seed,
        surface=surface_name,
        metrics=overall,
        tumours=tuple(tumours),
        surface_rmse_mm=0.0,
        palpation_path_length_m=float(length),
        robot_time_s=float(robot_time),
        wall_time_s=0.0,
        version=rmis.__version__,
        reason=reason,
        unconfirmed=tuple(unconfirmed),
        options=opts,
        force_map=acq.force_map,
        search=search,
        raster=acq.execution,
        edge_scan=edge_ex,
        edges=tuple(edges),
        profiles=tuple(profiles),
        actual_outlines=tuple(actual),
    )
    files = {}
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if opts.figures:
            from rmis.report.localize import write_figures

            _report(progress, "figures", 0.0)
            files.update(write_figures(out, result))
            _report(progress, "figures", 1.0)
    result = replace(result, wall_time_s=time.perf_counter() - t_start, files=files)
    if out_dir is not None:
        path = Path(out_dir) / "result.json"
        path.write_text(result.to_json() + "\n")
        files["result"] = path
    return result


# ============================================================================ localize


def _phantom(phantom):
    from rmis.plant.phantom import load_phantom

    return load_phantom(phantom)


def localize(
    phantom,
    n_paths: int = 16,
    seed: int = 0,
    surface: str = "ground-truth",
    out_dir=None,
    progress: Progress | None = None,
    **options,
) -> LocalizeResult:
    """Localise the tumours of ``phantom`` by sweeping palpation on the plant (``rmis localize``).

    Parameters
    ----------
    phantom : a built-in name (``planar``, ``curved``, ``kidney``), a spec file, a spec dict or
        a :class:`~rmis.plant.phantom.Phantom`.
    n_paths : edge-scan paths per tumour (>= 3).
    seed : seeds the plants' sensors (noise and drift): same seed, same numbers.
    surface : ``"ground-truth"`` (the phantom's surface) or ``"reconstructed"`` (not available
        yet: ``ValueError``).
    out_dir : if given, ``out_dir/result.json`` and the figures are written there.
    progress : ``progress(stage, fraction)`` after each step of each stage.
    options : any field of :class:`LocalizeOptions` (unknown names raise ``ValueError``).

    A phantom without a (detectable) tumour gives an empty ``tumours`` tuple and metrics that say
    so (sensitivity and IoU ``None`` in JSON when there is nothing to find), not an error.
    """
    t_start = time.perf_counter()
    n_paths = integer(n_paths, "n_paths", 3)
    seed = integer(seed, "seed", 0)
    opts = LocalizeOptions.from_kwargs(options)
    ph = _phantom(phantom)
    surf = _surface(ph, surface)
    acq = _acquire(ph, surf, seed, opts, progress)
    return _localize(ph, surf, surface, acq, n_paths, seed, opts, out_dir, progress, t_start)


# ============================================================================ Table I

#: The seed paper's Table I as we have it: IoU at 16 paths for the three phantoms, and the full
#: planar 16-path row. Entries we do not have are absent (``None`` in the tables).
PAPER_TABLE1: dict[tuple[str, int], dict[str, float]] = {
    ("planar", 16): {
        "sensitivity": 0.983,
        "specificity": 0.995,
        "iou": 0.948,
        "error_region_mm2": 9.0,
        "error_percent": 5.3,
    },
    ("curved", 16): {"iou": 0.896},
    ("kidney", 16): {"iou": 0.883},
}

TABLE_METRICS = (
    "sensitivity",
    "specificity",
    "iou",
    "error_region_mm2",
    "error_percent",
    "hausdorff_mm",
)
_TABLE_EXTRA = ("robot_time_s", "palpation_path_length_m", "wall_time_s")


@dataclass(frozen=True)
class Table1Row:
    """One phantom × paths row: mean and sample std (ddof 1; 0 for one seed) over the seeds of
    each metric and of the robot time, swept length and wall time, and the paper's values."""

    phantom: str
    paths: int
    seeds: tuple[int, ...]
    mean: dict
    std: dict
    paper: dict

    def cell(self, key: str, digits: int = 3) -> str:
        m, s = self.mean.get(key), self.std.get(key)
        if m is None or not math.isfinite(m):
            return "—"
        return f"{m:.{digits}f} ± {s:.{digits}f}"


@dataclass(frozen=True, eq=False)
class Table1Result:
    """:func:`table1`'s rows, every run's ``result.json`` object, and the files written."""

    rows: tuple[Table1Row, ...]
    runs: tuple[dict, ...]
    csv_path: Path | None
    markdown_path: Path | None
    wall_time_s: float

    def to_markdown(self) -> str:
        return table1_markdown(self.rows)


def _stats(values: list[float | None]) -> tuple[float, float]:
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


_DIGITS = {
    "sensitivity": 3,
    "specificity": 3,
    "iou": 3,
    "error_region_mm2": 1,
    "error_percent": 1,
    "hausdorff_mm": 2,
    "robot_time_s": 0,
    "palpation_path_length_m": 2,
    "wall_time_s": 0,
}
_HEADERS = {
    "sensitivity": "sensitivity",
    "specificity": "specificity",
    "iou": "IoU",
    "error_region_mm2": "error (mm²)",
    "error_percent": "error (%)",
    "hausdorff_mm": "Hausdorff (mm)",
    "robot_time_s": "robot time (s)",
    "palpation_path_length_m": "swept (m)",
    "wall_time_s": "wall (s)",
}


def table1_markdown(rows: Sequence[Table1Row]) -> str:
    """The table in Markdown: ours (mean ± std over seeds) with the paper's value in brackets."""
    keys = TABLE_METRICS + _TABLE_EXTRA
    head = "| phantom | paths | seeds | " + " | ".join(_HEADERS[k] for k in keys) + " |"
    lines = [head, "|" + "---|" * (3 + len(keys))]
    for r in rows:
        cells = []
        for k in keys:
            c = r.cell(k, _DIGITS[k])
            if k in r.paper:
                c += f" [{r.paper[k]:.{_DIGITS[k]}f}]"
            cells.append(c)
        lines.append(f"| {r.phantom} | {r.paths} | {len(r.seeds)} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Ours: mean ± std over the seeds; [paper]: the seed paper's Table I value.")
    return "\n".join(lines) + "\n"


def table1_csv(rows: Sequence[Table1Row], path) -> Path:
    """One row per phantom × paths: ``<metric>_mean``, ``<metric>_std``, ``<metric>_paper``."""
    path = Path(path)
    keys = TABLE_METRICS + _TABLE_EXTRA
    header = ["phantom", "paths", "seeds"]
    for k in keys:
        header += [f"{k}_mean", f"{k}_std", f"{k}_paper"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            line = [r.phantom, r.paths, " ".join(map(str, r.seeds))]
            for k in keys:
                m, s, p = r.mean.get(k), r.std.get(k), r.paper.get(k)
                line += [
                    "" if m is None or not math.isfinite(m) else repr(m),
                    "" if s is None or not math.isfinite(s) else repr(s),
                    "" if p is None else repr(p),
                ]
            w.writerow(line)
    return path


def table1(
    seeds: int = 3,
    out_dir="out/table1",
    paths: Sequence[int] = (8, 16),
    phantoms: Sequence[str] = ("planar", "curved", "kidney"),
    progress: Progress | None = None,
    **options,
) -> Table1Result:
    """Reproduce the seed paper's Table I (``rmis table1``): every phantom × path count over
    seeds 0 … ``seeds`` − 1, mean ± std beside the paper's numbers.

    Each run is exactly ``localize(phantom, n, seed, **options)`` (the raster of a phantom and
    seed does not depend on ``n``, so it is executed once and shared by the path counts).
    ``out_dir`` gets ``table1.csv``, ``table1.md`` and each run's ``<phantom>-<n>paths-seed<s>/
    result.json`` (figures only with ``figures=True`` in ``options``); ``None`` writes nothing.
    """
    t0 = time.perf_counter()
    seeds = integer(seeds, "seeds", 1)
    paths = tuple(integer(n, "paths", 3) for n in paths)
    if not paths:
        raise ValueError("paths: need at least one path count")
    phantoms = tuple(phantoms)
    if not phantoms:
        raise ValueError("phantoms: need at least one phantom")
    options = {"figures": False, **options}
    opts = LocalizeOptions.from_kwargs(options)
    loaded = [_phantom(p) for p in phantoms]  # bad names fail before any sweep
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    runs: dict[tuple[str, int], list[dict]] = {}
    total = len(loaded) * seeds
    done = 0
    for ph in loaded:
        surf = _surface(ph, "ground-truth")
        for s in range(seeds):
            sub = None
            if progress is not None:

                def sub(stage, f, _label=f"{ph.name} seed {s}"):
                    _report(progress, f"{_label}: {stage}", f)

            t_run = time.perf_counter()
            acq = _acquire(ph, surf, s, opts, sub)
            t_acq = time.perf_counter() - t_run
            for n in paths:
                run_dir = None if out is None else out / f"{ph.name}-{n}paths-seed{s}"
                t_n = time.perf_counter() - t_acq  # so each run's wall time includes the raster
                r = _localize(ph, surf, "ground-truth", acq, n, s, opts, run_dir, sub, t_n)
                runs.setdefault((ph.name, n), []).append(r.to_dict())
            done += 1
            _report(progress, "table1", done / total)
    rows = []
    for name in [p.name for p in loaded]:
        for n in paths:
            rs = runs[(name, n)]
            mean, std = {}, {}
            for k in TABLE_METRICS:
                mean[k], std[k] = _stats([r["metrics"][k] for r in rs])
            for k in _TABLE_EXTRA:
                mean[k], std[k] = _stats([r[k] for r in rs])
            rows.append(
                Table1Row(
                    phantom=name,
                    paths=n,
                    seeds=tuple(r["seed"] for r in rs),
                    mean=mean,
                    std=std,
                    paper=dict(PAPER_TABLE1.get((name, n), {})),
                )
            )
    csv_path = md_path = None
    if out is not None:
        csv_path = table1_csv(rows, out / "table1.csv")
        md_path = out / "table1.md"
        md_path.write_text(table1_markdown(rows))
    all_runs = tuple(r for rs in runs.values() for r in rs)
    return Table1Result(tuple(rows), all_runs, csv_path, md_path, time.perf_counter() - t0)
