"""Materials: laws, validation, spec parsing, and the Ecoflex presets against the Instron data."""

from __future__ import annotations

import numpy as np
import pytest

from rmis.data import shared_data_dir
from rmis.datasets.ecoflex import load_ecoflex_runs
from rmis.plant.materials import (
    LAWS,
    PRESETS,
    Material,
    law_small_strain_modulus,
    material_from_spec,
)

# RMS error of each preset over its 10 runs (tools/calibrate_ecoflex.py prints 0.397 and 1.754 kPa,
# 1.0 % and 1.5 % of the RMS stress); the bound leaves room for rounding of the shipped params.
PRESET_RMS_KPA = {"ecoflex-0030-50T": 0.45, "ecoflex-0030-0T": 1.9}
PRESET_RECIPE = {"ecoflex-0030-50T": "EF30_50T", "ecoflex-0030-0T": "EF30_0T"}


def test_neo_hookean_small_strain_slope_is_youngs_modulus():
    m = Material(youngs_modulus=30e3)
    eps = 1e-5
    slope = -float(m.uniaxial_nominal_stress(1.0 - eps)) / eps
    assert slope == pytest.approx(30e3, rel=1e-4)


@pytest.mark.parametrize(
    "law,params",
    [
        ("neo-hookean", (5e3,)),
        ("mooney-rivlin", (3e3, 2e3)),
        ("yeoh", (5e3, -100.0, 80.0)),
        ("ogden", (1e4, 3.0)),
    ],
)
def test_every_law_has_the_small_strain_modulus_it_declares(law, params):
    e = law_small_strain_modulus(law, params)
    m = Material(youngs_modulus=e, law=law, params=params)
    eps = 1e-6
    slope = -float(m.uniaxial_nominal_stress(1.0 - eps)) / eps
    assert slope == pytest.approx(e, rel=1e-4)
    # Compression is compressive and grows with compression.
    p = m.uniaxial_nominal_stress(np.linspace(0.4, 0.99, 30))
    assert np.all(p < 0) and np.all(np.diff(p) > 0)


def test_secant_modulus_tends_to_youngs_modulus_and_stiffens_for_neo_hookean():
    m = Material(youngs_modulus=30e3)
    s = m.secant_modulus([0.0, 1e-6, 0.2, 0.5])
    assert s[0] == 30e3 and s[1] == pytest.approx(30e3, rel=1e-4)
    # Neo-Hookean in compression: (lambda^-2 - lambda) / (3 eps); at 20 %: 1.2708.
    assert s[2] / 30e3 == pytest.approx((0.8**-2 - 0.8) / 0.6, rel=1e-9)
    assert s[3] > s[2] > s[1]


def test_with_modulus_rescales_law_shape():
    m = PRESETS["ecoflex-0030-50T"]
    m2 = m.with_modulus(2 * m.youngs_modulus)
    lam = np.linspace(0.4, 1.0, 13)
    assert np.allclose(m2.uniaxial_nominal_stress(lam), 2 * m.uniaxial_nominal_stress(lam))


def test_material_from_spec_forms():
    assert material_from_spec("ecoflex-0030-0T") is PRESETS["ecoflex-0030-0T"]
    m = material_from_spec({"preset": "ecoflex-0030-50T", "friction": 0.2})
    assert m.friction == 0.2 and m.law == "yeoh"
    assert m.params == PRESETS["ecoflex-0030-50T"].params
    m = material_from_spec({"youngs_modulus": 30e3, "poisson_ratio": 0.45})
    assert (m.youngs_modulus, m.poisson_ratio, m.law) == (30e3, 0.45, "neo-hookean")
    m = material_from_spec({"law": "mooney-rivlin", "params": [3e3, 2e3]})
    assert m.youngs_modulus == pytest.approx(30e3)
    m = material_from_spec({"preset": "ecoflex-0030-50T", "youngs_modulus": 30e3})
    assert m.youngs_modulus == 30e3 and m.law == "yeoh"


@pytest.mark.parametrize(
    "spec,field",
    [
        ("no-such-preset", "tumours\\[0\\].material"),
        ({"preset": "nope"}, "tumours\\[0\\].material.preset"),
        ({"youngs_modulus": -1.0}, "tumours\\[0\\].material.youngs_modulus"),
        ({"youngs_modulus": float("nan")}, "tumours\\[0\\].material.youngs_modulus"),
        ({"youngs_modulus": 3e4, "poisson_ratio": 0.5}, "tumours\\[0\\].material.poisson_ratio"),
        ({"youngs_modulus": 3e4, "friction": -0.1}, "tumours\\[0\\].material.friction"),
        ({"youngs_modulus": 3e4, "law": "hooke"}, "tumours\\[0\\].material.law"),
        ({"law": "yeoh", "params": [1.0, 2.0]}, "tumours\\[0\\].material.params"),
        ({"youngs_modulus": 3e4, "colour": "red"}, "tumours\\[0\\].material"),
        ({"poisson_ratio": 0.49}, "tumours\\[0\\].material.youngs_modulus"),
        (42, "tumours\\[0\\].material"),
    ],
)
def test_material_from_spec_errors_name_the_field(spec, field):
    with pytest.raises(ValueError, match=field):
        material_from_spec(spec, field="tumours[0].material")


def test_material_validation():
    with pytest.raises(ValueError, match="law"):
        Material(youngs_modulus=3e4, law="foo")
    with pytest.raises(ValueError, match="youngs_modulus"):
        Material(youngs_modulus=0.0)
    # Parameters that contradict the declared modulus.
    with pytest.raises(ValueError, match="disagrees"):
        Material(youngs_modulus=3e4, law="yeoh", params=(1e3, 0.0, 0.0))
    # A law that softens into instability in the compression a probe reaches.
    with pytest.raises(ValueError, match="monotone"):
        Material(youngs_modulus=6e3, law="yeoh", params=(1e3, -2e3, 0.0))
    assert set(LAWS) == {"neo-hookean", "mooney-rivlin", "yeoh", "ogden"}


@pytest.mark.parametrize("preset", sorted(PRESET_RECIPE))
def test_presets_reproduce_the_instron_curves(preset):
    root = shared_data_dir()
    if root is None:
        pytest.skip("shared data folder absent (set RMIS_SHARED_DATA): no Ecoflex curves")
    runs = load_ecoflex_runs(PRESET_RECIPE[preset], root)
    assert len(runs) == 10
    lam = np.concatenate([r.stretch for r in runs])
    p = np.concatenate([r.engineering_stress for r in runs])
    m = PRESETS[preset]
    res = m.uniaxial_nominal_stress(lam) - p
    rms = float(np.sqrt(np.mean(res**2)))
    rel = rms / float(np.sqrt(np.mean(p**2)))
    assert rms / 1e3 < PRESET_RMS_KPA[preset]
    assert rel < 0.02
    # The small-strain modulus sits near the data's own initial tangent (0-1 % strain), below
    # the paper's 31.85 / 103.46 kPa which are read over a stiffer 0.5-5 % window.
    e_data = []
    for r in runs:
        e = -r.engineering_strain
        s = -r.engineering_stress
        w = (e > 0.0) & (e < 0.01)
        e_data.append(np.polyfit(e[w], s[w], 1)[0])
    assert m.youngs_modulus == pytest.approx(np.mean(e_data), rel=0.15)
