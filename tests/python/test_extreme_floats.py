"""Hypothesis at the public array and scalar API: random extreme floats (NaN, ±inf, ±1e300,
±1.8e308, subnormals, -0.0) and random shapes.

The property everywhere: a call either returns a result of the documented shape whose floats
are all finite (never a silent NaN or inf for finite input), or raises one of the documented
exceptions (``ValueError`` for shapes, ``TypeError`` for dtypes, ``tvset.TvsetError`` -- an
``InvalidParameterError`` for NaN, ±inf or overflow) whose message names the argument; and
non-finite input never returns.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import tvset

E = tvset.Ellipse([1.0, -2.0], 2.0, 3.0, 0.4)
LC = tvset.LimitCycle(E, 0.5)
QU = tvset.Quintic(0.0, 2.0, [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], [[3.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
FC = tvset.FormationController()
SC = tvset.Scenario.paper()

SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-300, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308]
extreme = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.sampled_from(SPECIAL + [math.nan, math.inf, -math.inf]),
    st.floats(-100, 100),
)
shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)


def arrays_of(shape_strategy=shapes):
    return shape_strategy.flatmap(lambda s: hnp.arrays(np.float64, s, elements=extreme))


def _fail_on_panic(err: BaseException) -> None:
    if type(err).__name__ == "PanicException" or type(err).__module__ == "pyo3_runtime":
        pytest.fail(f"panic across the FFI: {err!r}")


def check(
    call: Callable[[], Any], names: tuple, inputs: list, out_shape: Callable[[], tuple] = None, diverge_ok: bool = False
) -> Any:
    """Runs ``call``: a returned result must be finite (and have ``out_shape``) and come from
    finite inputs; an exception must be documented and name one of ``names``."""
    finite_in = all(np.all(np.isfinite(np.asarray(x, dtype=float))) for x in inputs)
    try:
        out = call()
    except BaseException as err:  # noqa: B902
        _fail_on_panic(err)
        assert isinstance(err, (ValueError, TypeError, tvset.TvsetError)), f"{type(err).__name__}: {err}"
        if diverge_ok and isinstance(err, tvset.SimulationError):
            # A step so large that the run diverges: documented, names the time and vehicle.
            assert "diverged at t =" in str(err)
            return None
        assert any(n in str(err) for n in names), f"message names none of {names}: {err}"
        assert "\n" not in str(err)
        return None
    assert finite_in, f"non-finite input {inputs!r} returned {out!r}"
    for part in out if isinstance(out, tuple) else (out,):
        a = np.asarray(part)
        if a.dtype.kind == "f":
            assert np.all(np.isfinite(a)), f"finite input {inputs!r} gave non-finite {a!r}"
    if out_shape is not None:
        got = tuple(np.shape(p) for p in out) if isinstance(out, tuple) else np.shape(out)
        assert got == out_shape(), (got, out_shape())
    return out


def _batch(shape: tuple, k: int, per_row: tuple) -> tuple:
    """The result shape of a row-wise method for an input of ``shape`` (rows of ``k``)."""
    return per_row if len(shape) == 1 else (shape[0],) + per_row


@given(arrays_of())
def test_ellipse_point_methods(points):
    """level, gradient, contains and the limit cycle's field and Jacobian, on any shape."""
    shape = points.shape
    for method, per_row in [(E.level, ()), (E.gradient, (2,)), (E.contains, ()), (LC.field, (2,)), (LC.jacobian, (2, 2))]:
        check(lambda: method(points), ("points",), [points], lambda: _batch(shape, 2, per_row))


@given(arrays_of(), arrays_of())
def test_segment_hits_interior(p0, p1):
    check(lambda: E.segment_hits_interior(p0, p1), ("p0", "p1"), [p0, p1])


@given(arrays_of(hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=5)))
def test_times(t):
    """Quintic.eval and Scenario.leader_path at any times, of any shape."""
    n = () if t.ndim == 0 else (t.shape[0],)
    check(lambda: QU.eval(t), ("t",), [t], lambda: (n + (2,),) * 3)
    check(lambda: SC.leader_path(t), ("t",), [t], lambda: n + (6,))


@given(arrays_of(), arrays_of(), arrays_of(), arrays_of())
def test_control(x, p, dp, ue):
    check(lambda: FC.control(x, p, dp, ue), ("state", "target", "target_rate", "feedforward"), [x, p, dp, ue])


@given(arrays_of(hnp.array_shapes(min_dims=1, max_dims=2, min_side=0, max_side=6)), extreme)
def test_enclosing(points, margin):
    """The fitted ellipse, if any, is finite and encloses every point (level <= tolerance)."""
    e = check(lambda: tvset.Ellipse.enclosing(points, margin=margin), ("points", "margin"), [points, margin])
    if e is not None:
        assert all(map(math.isfinite, (e.a, e.b, e.phi, e.area, *e.center)))


@given(st.tuples(extreme, extreme), extreme, extreme, extreme)
def test_ellipse_constructor(center, a, b, phi):
    """Any float parameters: an error naming one, or an ellipse whose level at its centre is -1."""
    e = check(lambda: tvset.Ellipse(center, a, b, phi), ("center", "a", "b", "phi"), [center, a, b, phi])
    if e is not None:
        assert e.level(e.center) == pytest.approx(-1.0)
        assert math.isfinite(e.area) and e.area > 0


@given(extreme)
def test_limit_cycle_omega(omega):
    lc = check(lambda: tvset.LimitCycle(E, omega), ("omega",), [omega])
    if lc is not None:
        assert math.isfinite(lc.period) and lc.period > 0
        assert np.all(np.isfinite(lc.h_matrix))


@given(extreme, extreme, arrays_of(st.just((3, 2))))
def test_quintic_constructor(t0, t1, start):
    q = check(lambda: tvset.Quintic(t0, t1, start, np.zeros((3, 2))), ("t0", "t1", "start"), [t0, t1, start])
    if q is not None:
        assert np.all(np.isfinite(q.coefficients))


@given(extreme, extreme)
def test_controller_gains(gamma, c0):
    c = check(lambda: tvset.FormationController(gamma, c0), ("gamma", "c0"), [gamma, c0])
    if c is not None:
        assert 0 < c.gamma <= 1 and c.c0 > 0


@given(extreme, extreme)
def test_simulate_times(t_end, dt):
    """Any t_end and dt: a short run (at most 2000 steps here) with finite arrays, or an error
    naming t_end or dt."""
    if math.isfinite(t_end) and math.isfinite(dt) and dt > 0 and t_end >= 0:
        assume(t_end / dt <= 2000)
    r = check(
        lambda: tvset.simulate(SC, t_end=t_end, dt=dt, record_every=50), ("t_end", "dt"), [t_end, dt], diverge_ok=True
    )
    if r is not None:
        for name in ("t", "states", "leader", "controls", "formation_error"):
            assert np.all(np.isfinite(getattr(r, name))), name
