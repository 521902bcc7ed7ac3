"""rmis._validate: each check accepts good values and rejects the rest with "<name>: must …"."""

import math
import re

import numpy as np
import pytest

from rmis import _validate as v

NAME = "tumours[1].radius"  # a field path, as spec files report


def _rejects(fn, *args, must=True, **kw):
    """``fn(*args, **kw)`` raises a ValueError whose message starts with ``NAME:``."""
    with pytest.raises(ValueError, match="^" + re.escape(NAME) + r"(: |\[\d+\]: )") as err:
        fn(*args, **kw)
    if must:
        assert "must" in str(err.value), str(err.value)
    return str(err.value)


# ------------------------------------------------------------------------------------- number


@pytest.mark.parametrize(
    "value", [0, -3, 2.5, np.float32(1.5), np.int64(7), np.float64(-1e-9), 1e300]
)
def test_number_returns_a_float(value):
    x = v.number(value, NAME)
    assert type(x) is float and x == float(value)


@pytest.mark.parametrize(
    "value", [True, False, np.bool_(True), math.nan, math.inf, -math.inf, "abc", None, [1.0], {}]
)
def test_number_rejects_bools_non_finite_and_non_numbers(value):
    _rejects(v.number, value, NAME)


def test_number_reads_strings_only_when_lenient():
    assert v.number("2e-3", NAME) == 0.002
    assert "'2e-3'" in _rejects(v.number, "2e-3", NAME, strict=True)  # says what was passed
    assert v.number(np.float32(0.5), NAME, strict=True) == 0.5


def test_number_bounds_are_inclusive():
    assert v.number(1.0, NAME, minimum=1.0, maximum=1.0) == 1.0
    assert ">= 1" in _rejects(v.number, 0.5, NAME, minimum=1.0)
    assert "<= 2" in _rejects(v.number, 3, NAME, maximum=2.0)


# ------------------------------------------------------------------- positive, non_negative


def test_positive_and_non_negative_differ_at_zero():
    assert v.positive(1e-12, NAME) == 1e-12
    assert v.non_negative(0, NAME) == 0.0
    assert "> 0" in _rejects(v.positive, 0.0, NAME)
    assert ">= 0" in _rejects(v.non_negative, -1e-12, NAME)


@pytest.mark.parametrize("check", [v.positive, v.non_negative])
@pytest.mark.parametrize("value", [True, math.nan, math.inf, "x", -1.0])
def test_positive_and_non_negative_reject(check, value):
    _rejects(check, value, NAME)


@pytest.mark.parametrize("check", [v.positive, v.non_negative])
def test_positive_and_non_negative_are_strict_on_request(check):
    assert check("1", NAME) == 1.0
    _rejects(check, "1", NAME, strict=True)


# ------------------------------------------------------------------------------------ integer


@pytest.mark.parametrize("value", [0, 5, -2, np.int32(3), np.uint8(255)])
def test_integer_returns_an_int(value):
    n = v.integer(value, NAME)
    assert type(n) is int and n == int(value)


@pytest.mark.parametrize("value", [True, np.bool_(False), 3.0, np.float64(2), "3", None, math.nan])
def test_integer_rejects_bools_floats_and_strings(value):
    _rejects(v.integer, value, NAME)
    _rejects(v.integer, value, NAME, strict=True)


def test_integer_minimum():
    assert v.integer(8, NAME, 8) == 8
    assert ">= 8" in _rejects(v.integer, 7, NAME, 8)


# ------------------------------------------------------------------------------------- choice


def test_choice_accepts_only_the_listed_strings():
    options = ("mls", "linear")
    assert v.choice("linear", NAME, options) == "linear"
    msg = _rejects(v.choice, "no-such-option", NAME, options)
    assert "'mls', 'linear'" in msg and "'no-such-option'" in msg  # lists what is allowed
    for bad in ("MLS", "", None, 1, True, ("mls",)):
        _rejects(v.choice, bad, NAME, options)


# ------------------------------------------------------------------------------------- vector


def test_vector_returns_a_tuple_of_floats():
    assert v.vector([1, 2.5], NAME, 2) == (1.0, 2.5)
    assert v.vector(np.array([0.1, 0.2, 0.3]), NAME, 3, positive=True) == (0.1, 0.2, 0.3)
    assert v.vector(("1", 2), NAME, 2) == (1.0, 2.0)


@pytest.mark.parametrize(
    "value", [[1.0], [1.0, 2.0, 3.0], 1.0, np.array(2.0), "ab", b"ab", None, {"a": 1}]
)
def test_vector_rejects_the_wrong_length_and_non_sequences(value):
    assert "list of 2 numbers" in _rejects(v.vector, value, NAME, 2)


@pytest.mark.parametrize(
    ("value", "kw", "bad"),
    [
        ([1.0, math.nan], {}, 1),
        ([True, 1.0], {}, 0),
        ([1.0, "2"], {"strict": True}, 1),
        ([1.0, 0.0], {"positive": True}, 1),
        ([-1.0, 1.0], {"positive": True}, 0),
    ],
)
def test_vector_names_the_bad_element(value, kw, bad):
    msg = _rejects(v.vector, value, NAME, 2, **kw)
    assert msg.startswith(f"{NAME}[{bad}]: must")


# ------------------------------------------------------------------------------- finite_array


def test_finite_array_copies_to_float64_with_the_shape():
    src = [[1, 2, 3], [4, 5, 6]]
    a = v.finite_array(src, NAME, (None, 3))
    assert a.dtype == np.float64 and a.shape == (2, 3)
    b = np.ones((4, 2))
    c = v.finite_array(b, NAME, (4, None))
    assert c is not b and np.shares_memory(c, b) is False
    assert v.finite_array([], NAME, (None,)).shape == (0,)


@pytest.mark.parametrize(
    ("value", "shape", "want"),
    [
        (np.zeros(3), (None, 3), "(N, 3)"),
        (np.zeros((3, 2)), (None, 3), "(N, 3)"),
        (np.zeros((2, 3)), (3, None), "(3, N)"),
        (np.zeros((1, 2, 3)), (None, 3), "(N, 3)"),
        (5.0, (None,), "(N,)"),
    ],
)
def test_finite_array_rejects_wrong_shapes(value, shape, want):
    assert f"must have shape {want}" in _rejects(v.finite_array, value, NAME, shape)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_finite_array_rejects_non_finite_values(bad):
    msg = _rejects(v.finite_array, [[0.0, bad]], NAME, (None, 2), must=False)
    assert "NaN or infinity" in msg


@pytest.mark.parametrize("value", [[[1.0, 2.0], [3.0]], "abc", [1.0, None, object()], 1j])
def test_finite_array_rejects_what_is_not_numbers(value):
    _rejects(v.finite_array, value, NAME, (None,), must=False)


# ----------------------------------------------------------------------------------- as_array


def test_as_array_passes_contiguous_float64_through_without_a_copy():
    a = np.zeros((5, 3))
    assert v.as_array(a, NAME, 2, 3) is a
    strided = np.zeros((4, 6))[:, ::2]
    b = v.as_array(strided, NAME, 2, 3)
    assert b.flags.c_contiguous and b.dtype == np.float64 and b.shape == (4, 3)
    assert v.as_array([1, 2], NAME, 1).dtype == np.float64


def test_as_array_leaves_values_to_the_core():
    assert np.isnan(v.as_array([math.nan], NAME, 1)).all()  # C++ reports NaN with the name


@pytest.mark.parametrize(
    ("value", "ndim", "cols", "want"),
    [
        (np.zeros(3), 2, 3, "(N, 3)"),
        (np.zeros((3, 2)), 2, 3, "(N, 3)"),
        (np.zeros((3, 2)), 1, None, "1-D"),
        (5.0, 1, None, "1-D"),  # a scalar is not a 1-D array of one
    ],
)
def test_as_array_rejects_wrong_shapes(value, ndim, cols, want):
    assert want in _rejects(v.as_array, value, NAME, ndim, cols)


@pytest.mark.parametrize("value", [[[1.0, 2.0], [3.0]], "abc", [None, object()]])
def test_as_array_rejects_what_is_not_numbers(value):
    _rejects(v.as_array, value, NAME, 1, must=False)


# ------------------------------------------------------------------------------------- frozen


def test_frozen_is_a_read_only_contiguous_copy():
    src = np.arange(12.0).reshape(3, 4)[:, ::2]
    out = v.frozen(src)
    assert not out.flags.writeable and out.flags.c_contiguous
    assert np.array_equal(out, src) and not np.shares_memory(out, src)
    assert src.base is not None and src.base.flags.writeable  # the source is left alone
    with pytest.raises(ValueError, match="read-only"):
        out[0, 0] = 1.0
    assert v.frozen(np.array([True, False])).dtype == bool  # dtypes are kept


def test_all_lists_every_check():
    defined = {
        n
        for n, f in vars(v).items()
        if callable(f) and not n.startswith("_") and getattr(f, "__module__", "") == v.__name__
    }
    assert set(v.__all__) == defined


@pytest.mark.parametrize("value", [0, 1.5, np.float32(2.0), np.int64(-3), math.inf])
def test_is_number_accepts_real_numbers(value):
    assert v.is_number(value)


@pytest.mark.parametrize("value", [True, np.bool_(False), "1.0", None, [1.0], np.array([1.0])])
def test_is_number_rejects_bools_strings_and_containers(value):
    assert not v.is_number(value)
