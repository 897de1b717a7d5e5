"""Argument conversion: dtypes, lists, non-contiguous and byte-swapped arrays, empty batches,
shape and dtype errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tvset

E = tvset.Ellipse([1.0, -2.0], 2.0, 3.0, 0.4)
LC = tvset.LimitCycle(E, 0.5)
PTS = np.array([[0.0, 0.0], [1.0, -2.0], [3.5, 1.0], [-4.0, 2.5], [10.0, -7.0]])

POINT_METHODS = [E.level, E.gradient, E.contains, LC.field, LC.jacobian]


def variants(a: np.ndarray):
    """The same values in many forms numpy can convert."""
    yield "list", a.tolist()
    yield "tuple", tuple(map(tuple, a.tolist()))
    yield "float32", a.astype(np.float32)
    yield "float16", a.astype(np.float16)
    yield "int64", np.round(a).astype(np.int64)
    yield "int8", np.round(a).astype(np.int8)
    yield "uint8", np.abs(np.round(a)).astype(np.uint8)
    yield "fortran", np.asfortranarray(a)
    big = np.zeros((a.shape[0], 2 * a.shape[1]))
    big[:, ::2] = a
    yield "strided columns", big[:, ::2]
    tall = np.zeros((2 * a.shape[0], a.shape[1]))
    tall[::2] = a
    yield "strided rows", tall[::2]
    yield "reversed", a[::-1][::-1]
    yield "transposed", np.ascontiguousarray(a.T).T
    yield "big-endian", a.astype(">f8")
    yield "readonly", np.frombuffer(a.tobytes(), dtype=np.float64).reshape(a.shape)


@pytest.mark.parametrize("method", POINT_METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("kind, data", list(variants(PTS)), ids=[k for k, _ in variants(PTS)])
def test_every_form_gives_the_float64_result(method, kind, data):
    expected = method(np.asarray(data).astype(np.float64))
    got = method(data)
    assert got.dtype == expected.dtype
    np.testing.assert_array_equal(got, expected)
    if got.dtype != np.bool_:
        assert got.dtype == np.float64
    assert got.flags.c_contiguous and got.flags.writeable


@pytest.mark.parametrize(
    "method, shape",
    [
        (E.level, (0,)),
        (E.gradient, (0, 2)),
        (E.contains, (0,)),
        (LC.field, (0, 2)),
        (LC.jacobian, (0, 2, 2)),
    ],
    ids=lambda x: getattr(x, "__name__", str(x)),
)
def test_empty_batches(method, shape):
    for empty in (np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int32), np.empty((0, 2), np.float32)):
        out = method(empty)
        assert out.shape == shape


@pytest.mark.parametrize("method", POINT_METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("shape", [(3, 3), (3,), (), (0,), (2, 2, 2), (1, 4)])
def test_wrong_shapes_raise_value_error_naming_the_argument(method, shape):
    with pytest.raises(ValueError) as info:
        method(np.zeros(shape))
    assert not isinstance(info.value, tvset.TvsetError)
    shape_text = str(shape) if len(shape) != 1 else f"({shape[0]},)"
    assert str(info.value) == f"points must have shape (N, 2) or (2,), got {shape_text}"


@pytest.mark.parametrize("method", POINT_METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize(
    "bad",
    [
        np.array([["1", "2"]]),
        "ab",
        np.array([[1 + 1j, 2]]),
        np.array([[object(), 1.0]], dtype=object),
        [[1.0, None]],
        np.array([[True, False]]),
        np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
    ],
    ids=["str-array", "str", "complex", "object", "none", "bool", "datetime"],
)
def test_wrong_dtypes_raise_type_error(method, bad):
    with pytest.raises(TypeError, match="points must be a real numeric array"):
        method(bad)


def test_ragged_lists_raise_value_error_naming_the_argument():
    with pytest.raises(ValueError, match="points"):
        E.level([[1.0, 2.0], [3.0]])


@pytest.mark.parametrize("method", POINT_METHODS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_names_the_index(method, value):
    pts = PTS.copy()
    pts[3, 1] = value
    with pytest.raises(tvset.InvalidParameterError, match=r"points\[3, 1\]") as info:
        method(pts)
    assert isinstance(info.value, ValueError)
    with pytest.raises(tvset.InvalidParameterError, match=r"points\[0\]"):
        method([value, 0.0])
    with pytest.raises(tvset.InvalidParameterError):
        method(pts.astype(np.float32))


def test_segment_argument_errors():
    with pytest.raises(ValueError, match=r"p1 must have shape \(N, 2\) or \(2,\), got \(3,\)"):
        E.segment_hits_interior([0.0, 0.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="p0 and p1 must have the same shape"):
        E.segment_hits_interior(np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(tvset.InvalidParameterError, match=r"p0\[1\]"):
        E.segment_hits_interior([0.0, math.nan], [1.0, 1.0])
    assert E.segment_hits_interior(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_inputs_are_not_modified_and_outputs_are_fresh():
    pts = PTS.copy()
    out = LC.field(pts)
    np.testing.assert_array_equal(pts, PTS)
    assert not np.shares_memory(out, pts)
    out2 = LC.field(pts)
    out[:] = 0
    assert np.any(out2 != 0)


def test_large_batch_round_trip():
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(100_000, 2)) * 5
    lv = E.level(pts)
    assert lv.shape == (100_000,)
    np.testing.assert_array_equal(E.contains(pts), lv < 0)
