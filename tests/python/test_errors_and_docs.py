"""The exception hierarchy, the public namespace, and the docstring examples (doctests)."""

from __future__ import annotations

import doctest
import inspect

import pytest

import tvset


def test_exception_hierarchy():
    assert issubclass(tvset.TvsetError, Exception)
    assert issubclass(tvset.InvalidParameterError, tvset.TvsetError)
    assert issubclass(tvset.InvalidParameterError, ValueError)
    assert issubclass(tvset.ScenarioError, tvset.TvsetError)
    assert issubclass(tvset.ScenarioError, ValueError)
    assert issubclass(tvset.SimulationError, tvset.TvsetError)
    assert issubclass(tvset.SimulationError, RuntimeError)
    assert issubclass(tvset.TvsetIOError, tvset.TvsetError)
    assert issubclass(tvset.TvsetIOError, OSError)
    for cls in (tvset.TvsetError, tvset.InvalidParameterError, tvset.ScenarioError):
        assert cls.__module__ == "tvset"


def test_core_errors_arrive_as_the_python_classes():
    with pytest.raises(tvset.TvsetError):
        tvset.Ellipse([0.0, 0.0], 0.0, 1.0)
    try:
        tvset.FormationController(gamma=2.0)
    except ValueError as err:
        assert type(err) is tvset.InvalidParameterError
        assert "gamma" in str(err) and "2" in str(err)
    else:  # pragma: no cover
        pytest.fail("no error")


def test_public_namespace():
    for name in tvset.__all__:
        assert hasattr(tvset, name), name
    for name in ("Ellipse", "LimitCycle", "Quintic", "FormationController"):
        cls = getattr(tvset, name)
        assert cls.__module__ == "tvset"
        assert cls.__doc__ and "Examples" in cls.__doc__ and "Parameters" in cls.__doc__


def test_signatures():
    assert str(inspect.signature(tvset.Ellipse)) == "(center, a, b, phi=0.0)"
    assert str(inspect.signature(tvset.LimitCycle)) == "(ellipse, omega)"
    assert str(inspect.signature(tvset.Quintic)) == "(t0, t1, start, end)"
    assert str(inspect.signature(tvset.FormationController)) == "(gamma=0.2, c0=0.2)"
    assert str(inspect.signature(tvset.FormationController.control)) == (
        "(self, /, state, target, target_rate, feedforward)"
    )


def test_methods_have_numpydoc_docstrings():
    for cls, names in [
        (tvset.Ellipse, ["level", "gradient", "contains", "segment_hits_interior"]),
        (tvset.LimitCycle, ["field", "jacobian"]),
        (tvset.Quintic, ["eval"]),
        (tvset.FormationController, ["control"]),
    ]:
        for name in names:
            doc = getattr(cls, name).__doc__
            assert doc and "Parameters" in doc and "Returns" in doc and "Examples" in doc, name


def test_docstring_examples_run():
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(tvset, optionflags=flags, verbose=False)
    assert result.failed == 0
    # The module docstring, every class and every documented method carry examples.
    assert result.attempted >= 60
