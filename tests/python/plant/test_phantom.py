"""Phantom specs: loading from YAML/JSON/dict, placement rules, modulus field, validation."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rmis.data import shared_data_dir
from rmis.geometry import TriangleMesh, merge_meshes, write_mesh
from rmis.plant.phantom import Phantom, load_phantom
from rmis.plant.surfaces import SphereCap

REPO = Path(__file__).resolve().parents[3]

SPEC = {
    "name": "two-tumours",
    "surface": {"kind": "plane", "size": [0.04, 0.04], "thickness": 0.015},
    "material": {"youngs_modulus": 30.0e3, "poisson_ratio": 0.49, "friction": 0.3},
    "tumours": [
        {
            "shape": "ellipsoid",
            "center": [0.0, 0.0],
            "radii": [0.0075, 0.006, 0.003],
            "depth": 0.002,
            "youngs_modulus": 60.0e3,
        },
        {
            "shape": "disc",
            "center": [0.012, 0.012],
            "radius": 0.004,
            "depth": 0.002,
            "height": 0.003,
            "youngs_modulus": 10.0e3,
        },
    ],
    "sensor": {"noise_std": 0.003, "rate_hz": 500},
}

YAML = """
name: from-yaml
surface:
  kind: plane
  size: [0.04, 0.04]
  thickness: 15e-3
material: {youngs_modulus: 30.0e3, poisson_ratio: 0.49, friction: 0.3}
tumours:
  - shape: ellipsoid
    center: [0.0, 0.0]
    radii: [7.5e-3, 6e-3, 3e-3]
    depth: 2e-3
    youngs_modulus: 60.0e3
  - shape: disc
    center: [0.012, 0.012]
    radius: 0.004
    depth: 0.002
    height: 0.003
    youngs_modulus: 1.0e+4
sensor: {noise_std: 0.003, rate_hz: 500}
"""


def spec(**changes) -> dict:
    d = copy.deepcopy(SPEC)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        last = keys[-1]
        if value is _DROP:
            del node[last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return d


_DROP = object()


def test_dict_yaml_and_json_give_the_same_phantom(tmp_path):
    a = load_phantom(SPEC)
    (tmp_path / "p.yaml").write_text(YAML)
    b = load_phantom(tmp_path / "p.yaml")
    (tmp_path / "p.json").write_text(json.dumps(SPEC))
    c = load_phantom(str(tmp_path / "p.json"))
    assert isinstance(a, Phantom) and b.name == "from-yaml" and c.name == "two-tumours"
    for p in (b, c):
        assert p.thickness == a.thickness == 0.015
        assert p.material.youngs_modulus == 30e3
        assert [t.shape for t in p.tumours] == ["ellipsoid", "disc"]
        assert [t.youngs_modulus for t in p.tumours] == [60e3, 10e3]
        np.testing.assert_allclose(p.tumour_areas(), a.tumour_areas(), rtol=1e-12)
    assert a.sensor.noise_std == 0.003 and a.sensor.rate_hz == 500


def test_depth_places_the_top_under_the_surface():
    p = load_phantom(SPEC)
    e, d = p.tumours
    assert e.center[2] == pytest.approx(-0.002 - 0.003)
    assert d.z_top == pytest.approx(-0.002)
    np.testing.assert_allclose(p.tumour_depths(), [0.002, 0.002], atol=1e-9)


def test_modulus_field():
    p = load_phantom(SPEC)
    pts = np.array(
        [
            [0.0, 0.0, -0.004],  # inside the ellipsoid
            [0.0, 0.0, -0.0015],  # above it, in tissue
            [0.012, 0.012, -0.003],  # inside the soft disc
            [-0.015, 0.015, -0.010],  # tissue
            [0.0, 0.0, 0.0001],  # above the surface
            [0.0, 0.0, -0.0151],  # below the rigid base
            [0.03, 0.0, -0.005],  # off the footprint
        ]
    )
    e = p.modulus_at(pts)
    np.testing.assert_array_equal(e[:4], [60e3, 30e3, 10e3, 30e3])
    assert np.all(np.isnan(e[4:]))
    assert p.tumour_index_at(pts).tolist() == [0, -1, 1, -1, -1, -1, -1]
    # On a grid the stiff fraction matches the ellipsoid's volume.
    g = np.stack(
        np.meshgrid(*[np.linspace(-0.008, 0.008, 81)] * 2, np.linspace(-0.0085, -0.0015, 36)), -1
    )
    vals = p.modulus_at(g.reshape(-1, 3))
    cell = (0.016 / 80) ** 2 * (0.007 / 35)
    vol = np.count_nonzero(vals == 60e3) * cell
    assert vol == pytest.approx(4 / 3 * math.pi * 0.0075 * 0.006 * 0.003, rel=0.03)


def test_curved_surface_follows_the_height_above_the_centre():
    d = spec(surface={"kind": "sphere_cap", "size": [0.04, 0.04], "radius": 0.05})
    d["tumours"][1]["center"] = [0.01, 0.01]
    p = load_phantom(d)
    cap = SphereCap((0.04, 0.04), 0.05)
    h = float(cap.height(np.array([[0.01, 0.01]]))[0])
    assert h < -1e-3
    assert p.tumours[1].z_top == pytest.approx(h - 0.002)
    assert p.tumours[0].center[2] == pytest.approx(-0.005)
    # The base follows the surface: tissue is a layer of uniform vertical thickness.
    xy = np.array([[0.01, 0.01]])
    assert p.base_height(xy)[0] == pytest.approx(h - 0.015)


def test_extruded_polygon_depth_is_taken_at_its_centroid():
    d = spec(surface={"kind": "cylinder", "size": [0.04, 0.04], "radius": 0.05, "axis": "y"})
    d["tumours"] = [
        {
            "shape": "extruded_polygon",
            "polygon": [[0.004, -0.003], [0.010, -0.003], [0.010, 0.005], [0.004, 0.005]],
            "depth": 0.002,
            "height": 0.002,
            "material": "ecoflex-0030-0T",
        }
    ]
    p = load_phantom(d)
    t = p.tumours[0]
    h = math.sqrt(0.05**2 - 0.007**2) - 0.05
    assert t.z_top == pytest.approx(h - 0.002)
    assert t.material is not None and t.youngs_modulus == t.material.youngs_modulus
    assert t.youngs_modulus > 60e3  # the stiff (no thinner) Ecoflex preset


def test_surface_mesh_is_ground_truth():
    d = spec(surface={"kind": "cylinder", "size": [0.04, 0.036], "radius": 0.05, "axis": "x"})
    p = load_phantom(d)
    m = p.surface_mesh(1e-3)
    np.testing.assert_allclose(m.vertices[:, 2], p.surface.height(m.vertices[:, :2]), atol=1e-15)
    assert [o.area for o in p.outlines()] == pytest.approx(p.tumour_areas())


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"surface__kind": "torus"}, r"surface\.kind: unknown kind 'torus'"),
        ({"tumours__0__shape": "cube"}, r"tumours\[0\]\.shape: unknown shape 'cube'"),
        ({"colour": "red"}, r"spec\.colour: unknown field"),
        ({"surface__radius": 0.1}, r"surface\.radius: unknown field"),
        ({"tumours__1__radii": [1, 2, 3]}, r"tumours\[1\]\.radii: unknown field"),
        ({"tumours__1__radius": -0.002}, r"tumours\[1\]\.radius: must be > 0, got -0.002"),
        ({"tumours__0__radii": [0.007, 0.0, 0.003]}, r"tumours\[0\]\.radii\[1\]: must be > 0"),
        ({"surface__size": [0.04, -0.04]}, r"surface\.size\[1\]: must be > 0"),
        ({"surface__size": [0.04]}, r"surface\.size: must be a list of 2"),
        ({"surface__thickness": 0}, r"surface\.thickness: must be > 0"),
        ({"material__youngs_modulus": -1.0}, r"material"),
        ({"tumours__0__youngs_modulus": 0.0}, r"tumours\[0\]\.youngs_modulus: must be > 0"),
        (
            {"tumours__0__youngs_modulus": "stiff"},
            r"tumours\[0\]\.youngs_modulus: must be a number",
        ),
        ({"tumours__0__depth": -0.001}, r"tumours\[0\]\.depth: must be >= 0"),
        ({"tumours__0__depth": _DROP}, r"tumours\[0\]\.depth: required field is missing"),
        ({"tumours__1__center": [0.019, 0.012]}, r"tumours\[1\]: outline lies partly outside"),
        ({"tumours__1__center": [0.05, 0.0]}, r"tumours\[1\]\.center: .* outside the surface"),
        (
            {"tumours__1__height": 0.02},
            r"tumours\[1\]: the tumour's bottom is .* below the rigid base",
        ),
        (
            {"tumours__0__material": "ecoflex-0030-0T"},
            r"tumours\[0\]\.youngs_modulus: give exactly one",
        ),
        (
            {"tumours__0__youngs_modulus": _DROP, "tumours__0__material": "jelly"},
            r"tumours\[0\]\.material",
        ),
        (
            {"surface": {"kind": "cylinder", "size": [0.04, 0.04], "radius": 0.01}},
            r"surface\.radius",
        ),
        (
            {"surface": {"kind": "cylinder", "size": [0.04, 0.04], "radius": 0.1, "axis": "z"}},
            r"surface\.axis",
        ),
        ({"sensor": {"noise_std": -1.0}}, r"sensor\.noise_std"),
        ({"tumours": {"shape": "disc"}}, r"tumours: expected a list"),
        ({"surface__kind": _DROP}, r"surface\.kind: required field is missing"),
    ],
)
def test_validation_errors_name_the_field(changes, match):
    with pytest.raises(ValueError, match=match):
        load_phantom(spec(**changes))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        # A spec file's string is a typo to report, not a number to convert.
        ({"tumours__1__radius": "0.004"}, r"tumours\[1\]\.radius: must be a number, got '0.004'"),
        ({"surface__thickness": True}, r"surface\.thickness: must be a number, got True"),
        ({"surface__size": [0.04, "0.04"]}, r"surface\.size\[1\]: must be a number"),
        ({"material__friction": "0.3"}, r"material\.friction: must be a number"),
    ],
)
def test_spec_numbers_must_be_numbers(changes, match):
    with pytest.raises(ValueError, match=match):
        load_phantom(spec(**changes))


def test_tumour_top_poking_out_of_a_curved_surface():
    # A wide flat disc 0.5 mm under the apex of a tight sphere cap: its rim is above the surface.
    d = spec(surface={"kind": "sphere_cap", "size": [0.04, 0.04], "radius": 0.03})
    d["tumours"] = [
        {
            "shape": "disc",
            "center": [0.0, 0.0],
            "radius": 0.008,
            "depth": 0.0005,
            "height": 0.002,
            "youngs_modulus": 60e3,
        }
    ]
    with pytest.raises(ValueError, match=r"tumours\[0\]\.depth: the tumour's top is .* above"):
        load_phantom(d)
    d["tumours"][0]["depth"] = 0.002  # sagitta of r = 8 mm on R = 30 mm is 1.08 mm
    assert load_phantom(d).tumour_depths()[0] > 0.0009


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="neither a spec file nor a built-in"):
        load_phantom("no-such-phantom")
    (tmp_path / "bad.yaml").write_text("surface: [unclosed\n")
    with pytest.raises(ValueError, match="invalid YAML"):
        load_phantom(tmp_path / "bad.yaml")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="top level must be a mapping"):
        load_phantom(tmp_path / "list.json")
    (tmp_path / "p.txt").write_text("{}")
    with pytest.raises(ValueError, match=r"expected a \.yaml"):
        load_phantom(tmp_path / "p.txt")


# ----------------------------------------------------------------------------- mesh specs


def _bump_mesh_mm(n=61) -> TriangleMesh:
    """A 30 × 20 mm gentle dome in millimetres, lying with its palpated side towards +y."""
    x, z = np.meshgrid(np.linspace(-15, 15, n), np.linspace(-10, 10, n), indexing="ij")
    y = 3.0 * np.exp(-(x**2 + z**2) / 200.0) + 40.0
    v = np.column_stack([x.ravel(), y.ravel(), z.ravel() + 100.0])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate(
        [np.stack([a, c, b], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    )
    return TriangleMesh(v, f)


# file y up -> phantom z, file z -> phantom -y (a proper rotation about x).
Y_UP = [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]


def test_mesh_surface_and_tumour_share_file_coordinates(tmp_path, sphere_mesh):
    (tmp_path / "meshes").mkdir()
    write_mesh(tmp_path / "meshes" / "dome.ply", _bump_mesh_mm())
    # A 4 mm sphere centred at file y = 39 mm, under the dome (apex at file y = 43 mm).
    write_mesh(
        tmp_path / "meshes" / "lump.stl", sphere_mesh(2.0, [3.0, 39.0, 102.0], n_lat=16, n_lon=32)
    )
    d = {
        "name": "dome",
        "surface": {
            "kind": "mesh",
            "path": "meshes/dome.ply",
            "scale": 0.001,
            "transform": Y_UP,
            "thickness": 0.01,
        },
        "material": {"youngs_modulus": 30e3},
        "tumours": [{"shape": "mesh", "path": "meshes/lump.stl", "youngs_modulus": 60e3}],
    }
    (tmp_path / "dome.json").write_text(json.dumps(d))
    p = load_phantom(tmp_path / "dome.json")
    assert p.surface.max_height == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(p.surface.bounds, [-0.015, 0.015, -0.010, 0.010], atol=1e-12)
    lo, hi = p.tumours[0].bounds3d()
    # File (x, z) = (3, 102) mm is phantom (x, y) = (3, -2) mm after the rotation and recentring.
    np.testing.assert_allclose((lo + hi) / 2, [0.003, -0.002, -0.004], atol=2e-5)
    assert p.tumour_depths()[0] == pytest.approx(
        float(p.surface.height(np.array([[0.003, -0.002]]))[0]) + 0.002, abs=5e-5
    )
    e = p.modulus_at(np.array([[0.003, -0.002, -0.004], [0.003, -0.002, -0.0015]]))
    np.testing.assert_array_equal(e, [60e3, 30e3])
    # A dict spec resolves relative paths against base_dir; missing files name the field.
    with pytest.raises(ValueError, match=r"surface\.path: mesh file not found"):
        load_phantom(d)
    assert load_phantom(d, base_dir=tmp_path).tumours[0].area == pytest.approx(p.tumours[0].area)
    bad = copy.deepcopy(d)
    bad["surface"]["component"] = 1
    with pytest.raises(ValueError, match=r"surface\.component: 1 is out of range"):
        load_phantom(bad, base_dir=tmp_path)
    bad = copy.deepcopy(d)
    bad["surface"]["transform"] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    with pytest.raises(ValueError, match=r"surface\.transform: expected a 4x4"):
        load_phantom(bad, base_dir=tmp_path)


def test_shared_prefix_resolves_against_the_data_folder(tmp_path, monkeypatch):
    (tmp_path / "organs").mkdir()
    write_mesh(tmp_path / "organs" / "dome.vtk", _bump_mesh_mm(31))
    d = {
        "surface": {
            "kind": "mesh",
            "path": "shared:organs/dome.vtk",
            "scale": 1e-3,
            "transform": Y_UP,
        },
        "material": {"youngs_modulus": 30e3},
    }
    monkeypatch.setenv("RMIS_SHARED_DATA", str(tmp_path))
    assert shared_data_dir() == tmp_path.resolve()
    assert load_phantom(d).surface.kind == "mesh"
    monkeypatch.setenv("RMIS_SHARED_DATA", str(tmp_path / "absent"))
    assert shared_data_dir() is None
    with pytest.raises(ValueError, match=r"surface\.path: .* shared data folder"):
        load_phantom(d)


def test_kidney_shared_example():
    if shared_data_dir() is None:
        pytest.skip("shared data folder (../shared/data or $RMIS_SHARED_DATA) not present")
    p = load_phantom(REPO / "examples" / "phantoms" / "kidney-shared.yaml")
    assert p.name == "kidney-shared" and len(p.tumours) == 2
    xmin, xmax, ymin, ymax = p.surface.bounds
    assert 0.104 < xmax - xmin < 0.108 and 0.070 < ymax - ymin < 0.074  # the 106 × 72 mm kidney
    # Two ~17 mm spheres: top-view discs of ~230 mm², 6 to 10 mm under the surface.
    assert all(180e-6 < a < 260e-6 for a in p.tumour_areas())
    depths = sorted(p.tumour_depths())
    assert 0.005 < depths[0] < 0.0075 and 0.008 < depths[1] < 0.011
    for t in p.tumours:
        lo, hi = t.bounds3d()
        c = (lo + hi) / 2
        assert p.modulus_at(c[None])[0] == 60e3


def test_mesh_tumour_components(sphere_mesh):
    a = sphere_mesh(0.003, [-0.008, 0.0, -0.006], n_lat=16, n_lon=32)
    b = sphere_mesh(0.002, [0.008, 0.004, -0.005], n_lat=16, n_lon=32)
    frag = TriangleMesh([[0, 0, -0.01], [1e-4, 0, -0.01], [0, 1e-4, -0.01]], [[0, 1, 2]])
    both = merge_meshes([frag, a, b])
    d = spec()
    d["tumours"] = [{"shape": "mesh", "mesh": both, "youngs_modulus": 60e3}]
    with pytest.raises(ValueError, match=r"tumours\[0\]\.path: mesh: not closed"):
        load_phantom(d)  # the stray fragment is an open sheet
    d["tumours"][0]["min_component_vertices"] = 20
    with pytest.raises(ValueError, match=r"tumours\[0\].*separate pieces"):
        load_phantom(d)  # two spheres make two outlines: pick one per tumour
    d["tumours"] = [
        {
            "shape": "mesh",
            "mesh": both,
            "min_component_vertices": 20,
            "component": k,
            "youngs_modulus": 60e3,
        }
        for k in (0, 1)
    ]
    p = load_phantom(d)
    np.testing.assert_allclose(
        p.tumour_areas(), [math.pi * 0.003**2, math.pi * 0.002**2], rtol=0.01
    )
    assert p.tumour_index_at(np.array([[-0.008, 0, -0.006], [0.008, 0.004, -0.005]])).tolist() == [
        0,
        1,
    ]


def test_documented_example_loads():
    p = load_phantom(REPO / "examples" / "phantoms" / "sphere-cap-three-tumours.yaml")
    assert p.name == "sphere-cap-three-tumours" and p.material.name == "ecoflex-0030-50T"
    soft = [t for t in p.tumours if t.youngs_modulus < p.material.youngs_modulus]
    assert len(soft) == 1 and soft[0].shape == "extruded_polygon"
    # The same text is in docs/phantoms.md, so the documentation cannot drift from the loader.
    doc = (REPO / "docs" / "phantoms.md").read_text()
    body = (REPO / "examples" / "phantoms" / "sphere-cap-three-tumours.yaml").read_text()
    assert body.split("\n", 1)[1].strip() in doc


@pytest.mark.parametrize("name", ["calibration-disc", "calibration-slope", "planar-ellipsoid"])
def test_calibration_and_example_phantoms_are_what_their_comments_say(name):
    p = load_phantom(REPO / "examples" / "phantoms" / f"{name}.yaml")
    assert p.name == name and len(p.tumours) == 1
    if name == "calibration-slope":
        # Cover from 1.6 mm downhill to 3.0 mm uphill: the surface over the disc's rim.
        (t,) = p.tumours
        theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        rim = np.column_stack([0.012 + 0.0059 * np.cos(theta), 0.0059 * np.sin(theta)])
        h, _ = p.surface.height_normal(rim)
        cover = h - t.top_height(rim)
        assert 1.5e-3 < cover.min() < 1.7e-3 and 2.9e-3 < cover.max() < 3.1e-3
