"""Bad input at every public entry point of :mod:`tvset`: a documented exception naming the
argument, never a panic, a crash, a MemoryError or a silently wrong result.

``SPEC`` lists every public function, constructor, method and property of the package (the
namespace of ``tvset.__all__``), each with a valid call and the kind of every argument;
``test_the_spec_covers_the_whole_public_api`` fails when a public item or a parameter has no
entry, so new API cannot skip these checks. Each argument kind has its bad values
(``BAD[kind]``): wrong shapes, wrong dtypes, NaN and ±inf, None, wrong types, absurd sizes;
each bad value states the exception class it must raise. Array arguments are also passed
non-contiguous and Fortran-ordered, which must give exactly the contiguous result.

Documented behaviour (``docs/bad_inputs.md``, section "Python"): integer arrays and integer scalars are
accepted and converted to float64; bool arrays and bool scalars are refused (``TypeError``)
as are complex, object and string dtypes; shapes are a ``ValueError``; NaN, ±inf, domain
errors, absurd sizes and overflowing results an ``InvalidParameterError`` (a ``ValueError``).
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import pytest

import tvset

E = tvset.Ellipse([1.0, -2.0], 2.0, 3.0, 0.4)
E2 = tvset.Ellipse([30.0, 5.0], 1.0, 2.0, -0.3)
LC = tvset.LimitCycle(E, 0.5)
QU = tvset.Quintic(0.0, 2.0, [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], [[3.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
FC = tvset.FormationController(0.2, 0.2)
SC = tvset.Scenario.paper()
PTS = np.array([[0.0, 0.0], [1.0, -2.0], [3.5, 1.0], [-4.0, 2.5], [10.0, -7.0]])
RES = tvset.simulate(SC, t_end=0.5, record_every=10)
OB = tvset.Onboard(SC)
OB.control(SC.initial_states)


def _saved(tmp: str) -> str:
    return str(RES.save(os.path.join(tmp, "r.npz")))


# ---------------------------------------------------------------------------------------------
# Argument kinds and their bad values


@dataclass(frozen=True)
class Bad:
    """A bad value of an argument and the exception class it must raise."""

    label: str
    value: Any
    raises: Any  # an exception class or a tuple of them
    names_param: bool = True  # whether the message must contain the parameter's name


IPE = tvset.InvalidParameterError
HUGE_ROWS = 10**11  # 10¹¹ rows of 2 floats: 1.6 TB as float64, a broadcast view costs nothing


def _array_bads(trailing: Tuple[int, ...], batch: bool = True, scalar_ok: bool = False) -> List[Bad]:
    """Bad values of an array argument whose valid shapes are ``(N, *trailing)`` (if
    ``batch``) and ``trailing`` itself."""
    good = np.ones(trailing)
    wrong_last = trailing[:-1] + (trailing[-1] + 1,) if trailing else (3,)
    bads = [
        Bad("wrong trailing dim", np.ones(wrong_last), ValueError),
        Bad("wrong trailing dim batch", np.ones((2,) + wrong_last), ValueError),
        Bad("too many dims", np.ones((2, 2) + trailing), ValueError),
        Bad("empty (0,)", np.zeros((0,)), ValueError),
        Bad("empty (0, k+1)", np.zeros((0,) + wrong_last), ValueError),
        Bad("complex", good.astype(complex), TypeError),
        Bad("object", good.astype(object), TypeError),
        Bad("str", np.full(trailing, "1.0"), TypeError),
        Bad("bool", good.astype(bool), TypeError),
        Bad("None", None, TypeError),
        Bad("a str", "abc", TypeError),
        Bad("ragged list", [[1.0, 2.0], [3.0]], ValueError),
        Bad("NaN", np.where(np.arange(good.size).reshape(trailing) == good.size - 1, np.nan, good), IPE),
        Bad("+inf", np.where(np.arange(good.size).reshape(trailing) == 0, np.inf, good), IPE),
        Bad("-inf", np.where(np.arange(good.size).reshape(trailing) == 0, -np.inf, good), IPE),
        Bad("absurd size", np.broadcast_to(good, (HUGE_ROWS,) + trailing), (IPE, ValueError)),
    ]
    if not scalar_ok:
        bads.append(Bad("0-d", np.float64(1.0), ValueError))
    if not batch:
        bads.append(Bad("a batch", np.ones((2,) + trailing), ValueError))
    return bads


def _scalar_bads(optional: bool) -> List[Bad]:
    bads = [
        Bad("str", "1.0", TypeError),
        Bad("bool", True, TypeError),
        Bad("numpy bool", np.bool_(True), TypeError),
        Bad("complex", 1j, TypeError),
        Bad("list", [1.0], TypeError),
        Bad("array of 2", np.array([1.0, 2.0]), ValueError),
        Bad("NaN", float("nan"), IPE),
        Bad("+inf", float("inf"), IPE),
        Bad("-inf", float("-inf"), IPE),
        Bad("int beyond float64", 10**400, IPE),
    ]
    if not optional:
        bads.append(Bad("None", None, TypeError))
    return bads


def _int_bads(optional: bool, negative_ok: bool = False) -> List[Bad]:
    bads = [
        Bad("str", "3", TypeError),
        Bad("float", 3.0, TypeError),
        Bad("bool", True, TypeError),
        Bad("NaN", float("nan"), TypeError),
        Bad("beyond int64", 10**30, IPE),
    ]
    if not negative_ok:
        bads.append(Bad("negative", -1, IPE))
    if not optional:
        bads.append(Bad("None", None, TypeError))
    return bads


def _path_bads() -> List[Bad]:
    return [
        Bad("None", None, TypeError),
        Bad("int", 3, TypeError),
        Bad("bytes", b"x.npz", TypeError),
    ]


BAD: Dict[str, List[Bad]] = {
    "point2": _array_bads((2,)),
    "row4": _array_bads((4,)),
    "point2-batch": [b for b in _array_bads((2,)) if b.label != "0-d"] + [Bad("one point", np.ones(2), ValueError)],
    "fixed32": _array_bads((3, 2), batch=False),
    "fixed2": _array_bads((2,), batch=False),
    "times": [b for b in _array_bads((), scalar_ok=True) if "trailing" not in b.label and not b.label.startswith("empty")]
    + [Bad("2-d", np.ones((2, 2)), ValueError)],
    "radii": [
        Bad("wrong length", np.ones(4), ValueError),
        Bad("2-d", np.ones((3, 1)), ValueError),
        Bad("complex", np.ones(3, complex), TypeError),
        Bad("bool", np.ones(3, bool), TypeError),
        Bad("None", None, TypeError),
        Bad("NaN", np.array([1.0, np.nan, 1.0]), IPE),
        Bad("inf", np.array([1.0, 1.0, np.inf]), IPE),
        Bad("negative", np.array([1.0, -1.0, 1.0]), IPE),
    ],
    "real": _scalar_bads(optional=False),
    "real?": _scalar_bads(optional=True),
    "int?": _int_bads(optional=True),
    "threads?": _int_bads(optional=True) + [Bad("zero", 0, IPE)],
    "int": _int_bads(optional=False),
    "policy?": [
        Bad("int", 3, TypeError),
        Bad("bytes", b"paper", TypeError),
        Bad("unknown", "bogus", IPE),
    ],
    "hold?": [
        Bad("int", 1, TypeError),
        Bad("bytes", b"mean", TypeError),
        Bad("unknown", "zoh", IPE),
    ],
    # Onboard.control on the paper preset's two followers: exactly (2, 4) and (2, 2).
    "states": _array_bads((2, 4), batch=False),
    "accelerations?": [b for b in _array_bads((2, 2), batch=False) if b.label != "None"],
    "pair_levels?": [
        Bad("int", 1, TypeError),
        Bad("bytes", b"all", TypeError),
        Bad("unknown", "both", IPE),
    ],
    "grid-q": [
        Bad("str", "3", TypeError),
        Bad("float", 2.5, TypeError),
        Bad("bool", True, TypeError),
        Bad("None", None, TypeError),
        Bad("zero", 0, IPE),
        Bad("too many", 10**8, IPE),
    ],
    "grid-m?": [
        Bad("str", "1", TypeError),
        Bad("float", 1.5, TypeError),
        Bad("negative", -1, IPE),
        Bad("more than q", 6, IPE),
    ],
    "bool": [Bad("int", 1, TypeError), Bad("str", "yes", TypeError), Bad("float", 1.0, TypeError)],
    "text": [Bad("None", None, TypeError), Bad("int", 3, TypeError), Bad("bytes", b"{}", TypeError)],
    "json-text": [Bad("syntax", "{", tvset.ScenarioError, False), Bad("deep", "[" * 100_000, tvset.ScenarioError, False)],
    "toml-text": [Bad("syntax", "a = [", tvset.ScenarioError, False), Bad("deep", "a = " + "[" * 100_000, tvset.ScenarioError, False)],
    "dict": [
        Bad("None", None, TypeError),
        Bad("list", [1, 2], TypeError),
        Bad("object inside", {"leader": object()}, TypeError),
        Bad("empty", {}, tvset.ScenarioError, False),
    ],
    "scenario-path": _path_bads(),
    "result-path": _path_bads(),
    "ellipse": [Bad("None", None, TypeError), Bad("a LimitCycle", LC, TypeError), Bad("a list", [0.0, 0.0], TypeError)],
    "scenario": [Bad("None", None, TypeError), Bad("a dict", SC.to_dict(), TypeError), Bad("a str", "paper", TypeError)],
    "scenario?": [Bad("a dict", SC.to_dict(), TypeError), Bad("a str", "paper", TypeError)],
    "scenarios": [
        Bad("None", None, TypeError),
        Bad("one scenario", SC, TypeError),
        Bad("a str", "paper", TypeError),
        Bad("a None inside", [SC, None], TypeError),
    ],
    "vehicle": [
        Bad("str", "follower", TypeError),
        Bad("float", 1.0, TypeError),
        Bad("bool", True, TypeError),
        Bad("None", None, TypeError),
        Bad("out of range", 5, IndexError),
        Bad("negative", -2, IndexError),
    ],
    "count": [Bad("str", "3", TypeError), Bad("float", 3.5, TypeError), Bad("negative", -1, ValueError)],
    "result-data": [
        Bad("None", None, TypeError),
        Bad("missing keys", {"t": np.zeros(3)}, ValueError, False),
        Bad("bad shapes", {**RES.to_dict(), "states": np.zeros((2, 2, 4))}, ValueError, False),
    ],
    "flag": [Bad("int", 1, TypeError), Bad("str", "yes", TypeError)],
    "progress": [Bad("int", 1, TypeError), Bad("str", "yes", TypeError), Bad("float", 1.0, TypeError)],
    "results": [
        Bad("None", None, TypeError),
        Bad("one result", RES, TypeError),
        Bad("empty", [], IPE),
        Bad("a None inside", [RES, None], TypeError),
        Bad("different lengths", [RES, tvset.simulate(SC, t_end=0.2, record_every=10)], IPE),
    ],
}


# ---------------------------------------------------------------------------------------------
# The public API: every callable, a valid call, and the kind of each argument


@dataclass
class Entry:
    """How to call one public item: ``call(**kwargs)`` with ``valid`` arguments."""

    call: Callable[..., Any]
    valid: Dict[str, Any] = field(default_factory=dict)
    kinds: Dict[str, str] = field(default_factory=dict)
    array_args: Tuple[str, ...] = ()  # array arguments to pass non-contiguous / Fortran


def _method(obj: Any, name: str) -> Callable[..., Any]:
    return lambda **kw: getattr(obj, name)(**kw)


def _prop(obj: Any, name: str) -> Entry:
    return Entry(lambda: getattr(obj, name))


def _props(prefix: str, obj: Any, names: List[str]) -> Dict[str, Entry]:
    return {f"{prefix}.{n}": _prop(obj, n) for n in names}


SPEC: Dict[str, Entry] = {
    # -- Ellipse
    "Ellipse": Entry(
        tvset.Ellipse,
        {"center": [1.0, 2.0], "a": 2.0, "b": 3.0, "phi": 0.4},
        {"center": "fixed2", "a": "real", "b": "real", "phi": "real?"},
        ("center",),
    ),
    "Ellipse.level": Entry(_method(E, "level"), {"points": PTS}, {"points": "point2"}, ("points",)),
    "Ellipse.gradient": Entry(_method(E, "gradient"), {"points": PTS}, {"points": "point2"}, ("points",)),
    "Ellipse.contains": Entry(_method(E, "contains"), {"points": PTS}, {"points": "point2"}, ("points",)),
    "Ellipse.segment_hits_interior": Entry(
        _method(E, "segment_hits_interior"),
        {"p0": PTS, "p1": PTS[::-1].copy()},
        {"p0": "point2", "p1": "point2"},
        ("p0", "p1"),
    ),
    "Ellipse.enclosing": Entry(
        tvset.Ellipse.enclosing,
        {"points": PTS, "margin": 0.1, "tolerance": 1e-9, "max_iterations": 1000, "min_half_width": 0.1},
        {
            "points": "point2-batch",
            "margin": "real?",
            "tolerance": "real?",
            "max_iterations": "int?",
            "min_half_width": "real?",
        },
        ("points",),
    ),
    "Ellipse.enclosing_circles": Entry(
        tvset.Ellipse.enclosing_circles,
        {"centers": PTS[:3], "radii": np.array([0.5, 1.0, 0.2]), "tolerance": 1e-9, "max_iterations": 1000},
        {"centers": "point2-batch", "radii": "radii", "tolerance": "real?", "max_iterations": "int?"},
        ("centers",),
    ),
    "Ellipse.merge": Entry(tvset.Ellipse.merge, {"e1": E, "e2": E2}, {"e1": "ellipse", "e2": "ellipse"}),
    "Ellipse.inflate": Entry(_method(E, "inflate"), {"margin": 0.5}, {"margin": "real"}),
    **_props("Ellipse", E, ["center", "a", "b", "phi", "area"]),
    # -- LimitCycle
    "LimitCycle": Entry(tvset.LimitCycle, {"ellipse": E, "omega": 0.5}, {"ellipse": "ellipse", "omega": "real"}),
    "LimitCycle.field": Entry(_method(LC, "field"), {"points": PTS}, {"points": "point2"}, ("points",)),
    "LimitCycle.jacobian": Entry(_method(LC, "jacobian"), {"points": PTS}, {"points": "point2"}, ("points",)),
    **_props("LimitCycle", LC, ["ellipse", "omega", "period", "h_matrix"]),
    # -- Quintic
    "Quintic": Entry(
        tvset.Quintic,
        {"t0": 0.0, "t1": 2.0, "start": np.arange(6.0).reshape(3, 2), "end": np.ones((3, 2))},
        {"t0": "real", "t1": "real", "start": "fixed32", "end": "fixed32"},
        ("start", "end"),
    ),
    "Quintic.eval": Entry(_method(QU, "eval"), {"t": np.linspace(-1.0, 3.0, 7)}, {"t": "times"}, ("t",)),
    **_props("Quintic", QU, ["t0", "t1", "duration", "start", "end", "coefficients"]),
    # -- FormationController
    "FormationController": Entry(tvset.FormationController, {"gamma": 0.3, "c0": 0.5}, {"gamma": "real?", "c0": "real?"}),
    "FormationController.control": Entry(
        _method(FC, "control"),
        {
            "state": np.arange(12.0).reshape(3, 4) / 7,
            "target": np.ones((3, 4)),
            "target_rate": np.full(4, 0.5),
            "feedforward": np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]),
        },
        {"state": "row4", "target": "row4", "target_rate": "row4", "feedforward": "point2"},
        ("state", "target", "feedforward"),
    ),
    **_props("FormationController", FC, ["gamma", "c0"]),
    # -- Scenario
    "Scenario.paper": Entry(tvset.Scenario.paper),
    "Scenario.grid": Entry(tvset.Scenario.grid, {"q": 5, "m": 1}, {"q": "grid-q", "m": "grid-m?"}),
    "Scenario.from_json": Entry(tvset.Scenario.from_json, {"text": SC.to_json()}, {"text": "text"}),
    "Scenario.from_json#content": Entry(tvset.Scenario.from_json, {"text": SC.to_json()}, {"text": "json-text"}),
    "Scenario.from_toml": Entry(tvset.Scenario.from_toml, {"text": SC.to_toml()}, {"text": "text"}),
    "Scenario.from_toml#content": Entry(tvset.Scenario.from_toml, {"text": SC.to_toml()}, {"text": "toml-text"}),
    "Scenario.load": Entry(tvset.Scenario.load, {}, {"path": "scenario-path"}),
    "Scenario.from_dict": Entry(tvset.Scenario.from_dict, {"data": SC.to_dict()}, {"data": "dict"}),
    "Scenario.to_json": Entry(_method(SC, "to_json")),
    "Scenario.to_toml": Entry(_method(SC, "to_toml")),
    "Scenario.to_dict": Entry(_method(SC, "to_dict")),
    "Scenario.validate": Entry(_method(SC, "validate")),
    "Scenario.leader_path": Entry(_method(SC, "leader_path"), {"t": np.linspace(0.0, 9.0, 5)}, {"t": "times"}, ("t",)),
    **_props(
        "Scenario",
        SC,
        [
            "name",
            "n_followers",
            "n_obstacles",
            "obstacles",
            "ellipses",
            "limit_cycles",
            "offsets",
            "initial_states",
            "policy",
            "safety_level",
            "controller",
            "simulation",
        ],
    ),
    # -- simulation
    "simulate": Entry(
        tvset.simulate,
        {"scenario": SC, "t_end": 0.3, "dt": 0.01, "policy": "paper", "record_every": 3, "parallel": False},
        {
            "scenario": "scenario",
            "t_end": "real?",
            "dt": "real?",
            "policy": "policy?",
            "record_every": "int?",
            "parallel": "bool",
            "pair_levels": "pair_levels?",
        },
    ),
    # -- Onboard (a fresh controller per call: a call moves it on by a period)
    "Onboard": Entry(
        tvset.Onboard,
        {"scenario": SC, "dt": 0.01, "policy": "paper", "hold": "sample"},
        {"scenario": "scenario", "dt": "real?", "policy": "policy?", "hold": "hold?"},
    ),
    "Onboard.control": Entry(
        lambda **kw: tvset.Onboard(SC).control(**kw),
        {"states": SC.initial_states, "accelerations": np.array([[0.5, -1.0], [2.0, 0.25]])},
        {"states": "states", "accelerations": "accelerations?"},
        ("states", "accelerations"),
    ),
    **_props(
        "Onboard",
        OB,
        [
            "n_followers",
            "dt",
            "ticks",
            "t",
            "policy",
            "hold",
            "events",
            "modes",
            "mode_obstacles",
            "leader",
            "targets",
            "switches",
            "blocked",
        ],
    ),
    "instruction_set": Entry(tvset.instruction_set),
    "recycled_buffers": Entry(tvset.recycled_buffers, {"clear": False}, {"clear": "bool"}),
    "simulate_many": Entry(
        tvset.simulate_many,
        {"scenarios": [SC], "t_end": 0.3, "dt": 0.01, "policy": "paper", "record_every": 3, "threads": 1},
        {
            "scenarios": "scenarios",
            "t_end": "real?",
            "dt": "real?",
            "policy": "policy?",
            "record_every": "int?",
            "threads": "threads?",
            "return_errors": "flag",
            "stack": "flag",
            "progress": "progress",
            "pair_levels": "pair_levels?",
        },
    ),
    "BatchResult": Entry(tvset.BatchResult, {"results": [RES, RES]}, {"results": "results"}),
    "load": Entry(tvset.load, {}, {"path": "result-path"}),
    "SimResult": Entry(tvset.SimResult, {"data": RES.to_dict(), "scenario": SC}, {"data": "result-data", "scenario": "scenario?"}),
    "SimResult.mode_names": Entry(_method(RES, "mode_names"), {"vehicle": 1}, {"vehicle": "vehicle"}),
    "SimResult.summary": Entry(_method(RES, "summary"), {"max_events": 5}, {"max_events": "count"}),
    "SimResult.save": Entry(_method(RES, "save"), {}, {"path": "result-path"}),
    "SimResult.to_dict": Entry(_method(RES, "to_dict")),
    "SimResult.t_end": _prop(RES, "t_end"),
}

# Public names that are not callables (constants, exception classes) and need no cases.
NOT_CALLABLE = {"__version__", "MODE_NAMES", "EVENT_KINDS"}
EXCEPTIONS = {"TvsetError", "InvalidParameterError", "ScenarioError", "SimulationError", "TvsetIOError"}
# SimResult's data attributes (plain arrays and scalars set in __init__).
SIMRESULT_DATA = set(RES.__dict__)


def _public_items() -> List[Tuple[str, Any]]:
    """Every public callable of the package: functions, classes (their constructors), their
    methods, static methods and properties."""
    items: List[Tuple[str, Any]] = []
    for name in tvset.__all__:
        if name in NOT_CALLABLE or name in EXCEPTIONS:
            continue
        obj = getattr(tvset, name)
        if inspect.isclass(obj):
            if name != "Scenario":  # Scenario has no constructor, only the static ones
                items.append((name, obj))
            for attr in dir(obj):
                if attr.startswith("_"):
                    continue
                if name == "SimResult" and attr in SIMRESULT_DATA:
                    continue
                items.append((f"{name}.{attr}", getattr(obj, attr)))
        else:
            items.append((name, obj))
    return items


def _parameters(obj: Any) -> List[str]:
    if isinstance(obj, property) or not callable(obj) or type(obj).__name__ == "getset_descriptor":
        return []
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):  # pragma: no cover - every public callable has one
        return ["<no signature>"]
    return [p for p in sig.parameters if p not in ("self", "cls")]


def test_the_spec_covers_the_whole_public_api():
    """Every public item has an entry, and every parameter of it a kind with bad values."""
    public = _public_items()
    assert len(public) > 60
    names = {n for n, _ in public}
    covered = {n.split("#")[0] for n in SPEC}
    assert names - covered == set(), "public items without bad-input cases"
    assert covered - names == set(), "SPEC entries that are not public"
    for name, obj in public:
        params = set(_parameters(obj))
        kinds = set().union(*(e.kinds for n, e in SPEC.items() if n.split("#")[0] == name))
        assert params == kinds, f"{name}: parameters {sorted(params)} vs kinds {sorted(kinds)}"
        for kind in (SPEC[name].kinds or {}).values():
            assert BAD[kind], kind
    # Every public exception and constant is accounted for.
    assert set(tvset.__all__) == {n for n in names if "." not in n} | NOT_CALLABLE | EXCEPTIONS | {"Scenario"}


def _cases():
    for name, entry in SPEC.items():
        for param, kind in entry.kinds.items():
            for bad in BAD[kind]:
                yield pytest.param(name, param, bad, id=f"{name}-{param}-{bad.label}")


def _fail_on_panic(err: BaseException) -> None:
    """A pyo3 panic crossing the FFI (``pyo3_runtime.PanicException``) is always a bug."""
    if type(err).__name__ == "PanicException" or type(err).__module__ == "pyo3_runtime":
        pytest.fail(f"panic across the FFI: {err!r}")


def _valid_kwargs(name: str, entry: Entry, tmp: str) -> Dict[str, Any]:
    kw = dict(entry.valid)
    if "path" in entry.kinds:
        if entry.kinds["path"] == "scenario-path":
            p = os.path.join(tmp, "s.json")
            with open(p, "w") as f:
                f.write(SC.to_json())
            kw["path"] = p
        elif name == "load":
            kw["path"] = _saved(tmp)
        else:
            kw["path"] = os.path.join(tmp, "out.npz")
    return kw


def test_every_valid_call_works(tmp_path):
    """The valid calls of SPEC succeed (so that each bad case differs from a good call in the
    one argument it breaks)."""
    for name, entry in SPEC.items():
        entry.call(**_valid_kwargs(name, entry, str(tmp_path)))


@pytest.mark.parametrize("name, param, bad", list(_cases()))
def test_bad_argument_raises_the_documented_exception(name, param, bad, tmp_path):
    """Each bad value of each argument raises its documented class (never a panic, a
    MemoryError or a plain RuntimeError), and the message names the argument."""
    entry = SPEC[name]
    kw = _valid_kwargs(name, entry, str(tmp_path))
    kw[param] = bad.value
    try:
        entry.call(**kw)
    except BaseException as err:  # noqa: B902 - a panic derives from BaseException
        _fail_on_panic(err)
        assert not isinstance(err, MemoryError), f"{name}({param}={bad.label}): MemoryError"
        assert isinstance(err, bad.raises), f"{name}({param}={bad.label}): {type(err).__name__}: {err}"
        if bad.names_param:
            assert param in str(err), f"{name}({param}={bad.label}): message does not name {param}: {err}"
        assert "\n" not in str(err), f"{name}({param}={bad.label}): a multi-line message: {err!r}"
    else:
        pytest.fail(f"{name}({param}={bad.label}) did not raise")


def _layouts(a: np.ndarray):
    """The same values as non-contiguous and Fortran-ordered arrays."""
    a = np.asarray(a, dtype=np.float64)
    yield "fortran", np.asfortranarray(a)
    big = np.zeros(a.shape + (2,))
    big[..., 0] = a
    yield "strided last axis", big[..., 0]
    if a.ndim >= 1 and a.shape[0] > 0:
        tall = np.zeros((2 * a.shape[0],) + a.shape[1:])
        tall[::2] = a
        yield "strided rows", tall[::2]
        yield "negative stride", a[::-1].copy()[::-1]
    yield "readonly", np.frombuffer(a.tobytes(), dtype=np.float64).reshape(a.shape)


def _same(x: Any, y: Any) -> bool:
    if isinstance(x, tuple):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y))
    if isinstance(x, tvset.Ellipse):
        return x == y
    return bool(np.array_equal(np.asarray(x), np.asarray(y)))


@pytest.mark.parametrize(
    "name, param", [(n, p) for n, e in SPEC.items() for p in e.array_args], ids=lambda v: str(v)
)
def test_non_contiguous_and_fortran_arrays_give_the_contiguous_result(name, param):
    """Layout never changes a result: every array argument, passed Fortran-ordered, strided,
    reversed-then-reversed or read-only, gives exactly the C-contiguous call's result."""
    entry = SPEC[name]
    expected = entry.call(**entry.valid)
    for label, arr in _layouts(entry.valid[param]):
        got = entry.call(**{**entry.valid, param: arr})
        assert _same(got, expected), f"{name}({param}) as {label}"


def test_integer_arrays_and_scalars_are_converted():
    """Documented: integer dtypes and Python ints are accepted and mean their float64 value."""
    pts = np.array([[0, 0], [1, -2], [3, 1]])
    assert np.array_equal(E.level(pts), E.level(pts.astype(float)))
    assert tvset.Ellipse([1, 2], 2, 3) == tvset.Ellipse([1.0, 2.0], 2.0, 3.0)
    assert tvset.FormationController(np.int64(1), 2) == tvset.FormationController(1.0, 2.0)
    r = tvset.simulate(SC, t_end=np.int32(1), record_every=np.uint8(10))
    assert r.t[-1] == 1.0 and len(r.t) == 11


def test_optional_none_means_the_default():
    """``None`` for an optional argument is its default (documented in each signature)."""
    assert tvset.Ellipse([1.0, 2.0], 2.0, 3.0, None) == tvset.Ellipse([1.0, 2.0], 2.0, 3.0, 0.0)
    assert tvset.FormationController(None, None) == tvset.FormationController()
    assert tvset.Ellipse.enclosing(PTS, None, None, None) == tvset.Ellipse.enclosing(PTS)


def test_empty_batches_give_empty_results():
    """An empty ``(0, 2)`` batch is valid and gives an empty result of the batch's layout."""
    empty = np.zeros((0, 2))
    assert E.level(empty).shape == (0,)
    assert E.gradient(empty).shape == (0, 2)
    assert E.contains(empty).shape == (0,)
    assert LC.field(empty).shape == (0, 2)
    assert LC.jacobian(empty).shape == (0, 2, 2)
    assert QU.eval(np.zeros(0))[0].shape == (0, 2)
    assert SC.leader_path(np.zeros(0)).shape == (0, 6)
    assert FC.control(np.zeros((0, 4)), np.zeros(4), np.zeros(4), np.zeros(2)).shape == (0, 2)


# ---------------------------------------------------------------------------------------------
# Finite input whose result overflows float64, and degenerate parameters


@pytest.mark.parametrize(
    "label, call, param",
    [
        ("level at ±1e308 across the centre", lambda: tvset.Ellipse([-1e308, 0.0], 1.0, 1.0).level([1e308, 0.0]), "points"),
        ("level at 1e300", lambda: E.level([[0.0, 0.0], [1e300, 1e300]]), "points[1]"),
        ("field at 1e300", lambda: LC.field([1e300, -1e300]), "points[0]"),
        ("jacobian at 1e300", lambda: LC.jacobian([[1e300, 1e300]]), "points[0]"),
        ("quintic at t = 1e300", lambda: QU.eval([0.0, 1e300]), "t[1]"),
        ("quintic of duration 1e-300", lambda: tvset.Quintic(0.0, 1e-300, np.zeros((3, 2)), np.ones((3, 2))), "t1 - t0"),
        # (At 1e300 the control is finite, ~5e300: evaluated rescaled. At 1e308, |u| > float64.)
        ("control at 1e308", lambda: FC.control([1e308] * 4, [0.0] * 4, [0.0] * 4, [0.0, 0.0]), "state"),
        ("semi-axes 1e-320", lambda: tvset.Ellipse([0.0, 0.0], 1e-320, 1.0), "a"),
        ("semi-axes 1e300", lambda: tvset.Ellipse([0.0, 0.0], 1e300, 1e300), "a"),
        ("omega 1e-320", lambda: tvset.LimitCycle(E, 1e-320), "omega"),
        ("inflate by 1e308", lambda: E.inflate(1e308), "margin"),
        ("enclosing with margin 1e300", lambda: tvset.Ellipse.enclosing([[0.0, 0.0]], margin=1e300), "margin"),
    ],
)
def test_overflowing_results_are_refused_not_returned(label, call, param):
    """Finite input never yields inf or NaN: the result that would overflow is an
    InvalidParameterError naming the input (and its index)."""
    with pytest.raises(tvset.InvalidParameterError) as info:
        call()
    assert param in str(info.value), str(info.value)
    assert len(str(info.value)) < 400, "numbers are printed short (1e300, not 301 digits)"


# ---------------------------------------------------------------------------------------------
# Absurd sizes, in a subprocess: a regression would abort the interpreter


def _isolated(code: str) -> subprocess.CompletedProcess:
    prog = "import numpy as np, tvset\n" + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "label, code, fragment",
    [
        ("terabytes of recorded samples", "tvset.simulate(tvset.Scenario.paper(), t_end=1e9, dt=1e-3)", "record_every"),
        ("1e303 steps", "tvset.simulate(tvset.Scenario.paper(), t_end=1e300, dt=1e-3)", "t_end"),
        ("a look-ahead of 6e9 steps (dt = 1e-9)", "tvset.simulate(tvset.Scenario.paper(), t_end=0.0, dt=1e-9)", "dt"),
        ("a look-ahead of 6e300 steps (dt = 1e-300)", "tvset.simulate(tvset.Scenario.paper(), t_end=0.0, dt=1e-300)", "dt"),
        ("tiny dt in a batch", "tvset.simulate_many([tvset.Scenario.paper()], t_end=0.0, dt=1e-12)", "dt"),
        ("a 1.6 TB broadcast batch", "tvset.Ellipse([0, 0], 1, 1).level(np.broadcast_to(np.zeros(2), (10**11, 2)))", "points"),
        ("10¹² times", "tvset.Scenario.paper().leader_path(np.broadcast_to(0.0, (10**12,)))", "t"),
        ("many runs too large together", "tvset.simulate_many([tvset.Scenario.paper()] * 10**4, t_end=1e4, dt=1e-3)", "record_every"),
    ],
)
def test_absurd_sizes_are_clear_errors_before_allocating(label, code, fragment):
    """A request for terabytes is an InvalidParameterError naming the parameter, raised before
    anything is allocated: the interpreter neither aborts nor raises MemoryError."""
    out = _isolated(
        f"""
        try:
            {code}
        except tvset.InvalidParameterError as err:
            print("IPE", err)
        """
    )
    assert out.returncode == 0, f"{label}: exit {out.returncode}: {out.stderr[-500:]}"
    assert out.stdout.startswith("IPE "), (out.stdout, out.stderr[-500:])
    assert fragment in out.stdout, out.stdout
    assert ("too large" in out.stdout) or ("1e12 steps" in out.stdout), out.stdout


# ---------------------------------------------------------------------------------------------
# Files


def test_scenario_load_bad_files(tmp_path):
    """Scenario.load: a missing file, a directory, a binary file, a huge file (/dev/zero) and
    a malformed file are each one documented exception whose message names the file (and the
    field for a malformed one)."""
    missing = tmp_path / "missing.json"
    with pytest.raises(tvset.TvsetIOError, match="missing.json"):
        tvset.Scenario.load(missing)
    with pytest.raises(tvset.TvsetIOError, match="directory"):
        tvset.Scenario.load(tmp_path)
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(tvset.TvsetIOError, match="UTF-8"):
        tvset.Scenario.load(binary)
    if os.path.exists("/dev/zero"):
        with pytest.raises(tvset.TvsetIOError, match="MiB"):
            tvset.Scenario.load("/dev/zero")
    d = SC.to_dict()
    d["followers"][1]["offset"] = [1.0]
    bad = tmp_path / "bad.json"
    bad.write_text(__import__("json").dumps(d))
    with pytest.raises(tvset.ScenarioError) as info:
        tvset.Scenario.load(bad)
    assert "bad.json" in str(info.value) and "followers[1].offset" in str(info.value)
    toml = tmp_path / "bad.toml"
    toml.write_text(SC.to_toml().replace("gamma = 0.2", "gamma = 'x'"))
    with pytest.raises(tvset.ScenarioError) as info:
        tvset.Scenario.load(toml)
    assert "bad.toml" in str(info.value) and "controller.gamma" in str(info.value)


@pytest.mark.parametrize("name, hint", [("s.tml", True), ("s.txt", True), ("s", True), ("s.json", False), ("s.JSON", False)])
def test_a_scenario_file_read_as_json_says_so_when_its_name_does_not(tmp_path, name, hint):
    # TOML text in a file not named *.toml is read as JSON: the syntax error says why.
    path = tmp_path / name
    path.write_text(SC.to_toml())
    with pytest.raises(tvset.ScenarioError, match="scenario error at `<root>`") as info:
        tvset.Scenario.load(path)
    said = "(read as JSON: only a file whose name ends in .toml is read as TOML)" in str(info.value)
    assert said == hint, str(info.value)
    # A field error of valid JSON is not a syntax error: no hint.
    d = SC.to_dict()
    d["controller"]["gamma"] = "x"
    path.write_text(__import__("json").dumps(d))
    with pytest.raises(tvset.ScenarioError, match="controller.gamma") as info:
        tvset.Scenario.load(path)
    assert "read as JSON" not in str(info.value)


def test_load_bad_result_files(tmp_path):
    """tvset.load: a missing file, a non-npz file, an npz without `meta`, and an npz whose
    arrays do not fit its q and m are each a TvsetIOError naming the file."""
    with pytest.raises(tvset.TvsetIOError, match="nope.npz"):
        tvset.load(tmp_path / "nope.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(tvset.TvsetIOError, match="junk.npz"):
        tvset.load(junk)
    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))
    with pytest.raises(tvset.TvsetIOError, match="meta"):
        tvset.load(plain)
    good = RES.save(tmp_path / "good.npz")
    with np.load(good) as npz:
        parts = {k: npz[k] for k in npz.files}
    parts["states"] = parts["states"][:, :1]
    broken = tmp_path / "broken.npz"
    np.savez(broken, **parts)
    with pytest.raises(tvset.TvsetIOError) as info:
        tvset.load(broken)
    assert "broken.npz" in str(info.value) and "states" in str(info.value)
