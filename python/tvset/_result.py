"""Simulation results: :func:`simulate`, :class:`SimResult`, :func:`load`."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, Iterator, List, Literal, Mapping, Optional, Sequence, Union, overload

import numpy as np

from . import _tvset
from ._errors import InvalidParameterError, TvsetIOError
from ._tvset import EVENT_KINDS, MODE_NAMES, Scenario

__all__ = ["SimResult", "BatchResult", "simulate", "simulate_many", "load", "MODE_NAMES", "EVENT_KINDS"]

# Bumped whenever the layout of the .npz files written by SimResult.save changes.
_FORMAT = "tvset.SimResult/1"

# The arrays of a result, in the order they are documented and saved.
_ARRAYS = (
    "t",
    "states",
    "leader",
    "controls",
    "modes",
    "mode_obstacles",
    "formation_error",
    "min_level",
    "peak_control",
    "control_energy",
    "switches",
    "blocked",
)
_DTYPES = {
    "modes": np.uint8,
    "mode_obstacles": np.int32,
    "switches": np.uint32,
    "blocked": np.bool_,
}

PathLike = Union[str, "os.PathLike[str]"]

# The scalars of a result (besides the arrays and the events).
_SCALARS = ("final_formation_error", "policy", "dt", "q", "m")

# The guarded policy's safety guarantee, min l >= -1e-6 (README, "What it computes"): the summary's verdict.
_SAFETY_TOLERANCE = 1e-6


def _path_arg(path: Any, name: str = "path") -> Path:
    """``path`` as a :class:`pathlib.Path`; a ``TypeError`` naming ``name`` for anything that
    is not a ``str`` or ``os.PathLike`` (``None``, bytes, numbers)."""
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a str or os.PathLike, got {type(path).__name__} {path!r:.60}")
    return Path(os.fspath(path))


def _int_arg(value: Any, name: str) -> int:
    """``value`` as an ``int``; a ``TypeError`` naming ``name`` for bools, floats, strings."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r:.60}")
    return int(value)


def _check_layout(arrays: Mapping[str, np.ndarray], q: int, m: int) -> None:
    """A ``ValueError`` naming the first array whose shape does not fit ``q`` and ``m``."""
    n = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1
    # One column per obstacle, or one for them all (large runs: see ``SimResult.min_level``).
    columns = 1 if m > 1 and arrays["min_level"].shape[-1:] == (1,) else m
    expected = {
        "t": (n,),
        "states": (n, q, 4),
        "leader": (n, 6),
        "controls": (n, q, 2),
        "modes": (n, q + 1),
        "mode_obstacles": (n, q + 1),
        "formation_error": (n,),
        "min_level": (q + 1, columns),
        "peak_control": (q,),
        "control_energy": (q,),
        "switches": (q + 1,),
        "blocked": (q + 1,),
    }
    for name in _ARRAYS:
        if arrays[name].shape != expected[name] or n < 0:
            raise ValueError(
                f"data[{name!r}] must have shape {expected[name] if n >= 0 else '(n,)'} "
                f"(n = len(t), q = {q}, m = {m}), got {arrays[name].shape}"
            )


def _vehicle_name(v: Union[str, int]) -> str:
    return "leader" if v == "leader" else f"follower {v}"


def _level_text(x: float) -> str:
    """A level for the summary: four decimals, or three significant digits in scientific
    notation when that would show a nonzero value as ``0.0000`` or ``-0.0000`` (an entry of
    ``-1.2e-05`` must not read as zero)."""
    x = float(x)
    return f"{x:.3e}" if x != 0.0 and abs(x) < 5e-5 else f"{x:.4f}"


class SimResult:
    """The recorded run of a scenario (returned by :func:`simulate`).

    With ``n`` recorded times, ``q`` followers and ``m`` obstacles:

    Attributes
    ----------
    t : numpy.ndarray, shape (n,)
        Recorded times (every ``record_every``-th step, and the last).
    states : numpy.ndarray, shape (n, q, 4)
        Follower states ``[x, y, ẋ, ẏ]``.
    leader : numpy.ndarray, shape (n, 6)
        The leader's reference ``x, y, ẋ, ẏ, ẍ, ÿ`` (its avoidance manoeuvres included).
    controls : numpy.ndarray, shape (n, q, 2)
        The controls ``[u_x, u_y]`` applied at the recorded times.
    modes : numpy.ndarray of uint8, shape (n, q + 1)
        Mode codes, leader first: 0 nominal, 1 transition_in, 2 on_cycle, 3 transition_out
        (the names are :data:`MODE_NAMES`).
    mode_obstacles : numpy.ndarray of int32, shape (n, q + 1)
        The obstacle of each vehicle's current encounter, -1 in nominal mode.
    formation_error : numpy.ndarray, shape (n,)
        ``maxᵢ |ηᵢ − pᵢ|``, ``pᵢ`` the formation target of eq 28 around the leader's
        reference (its avoidance manoeuvres included; not around its nominal path).
    events : list of dict
        The event log in time order; keys ``t`` (float), ``vehicle`` (``"leader"`` or the
        follower's index), ``kind`` (one of :data:`EVENT_KINDS`) and ``obstacle`` (int).
    min_level : numpy.ndarray, shape (q + 1, m) or (q + 1, 1)
        ``min(k, l_min)``: the minimum ``l_min`` of the level function ``l`` (eq 14) over every
        integration step (each judged on the cubic interpolant of ``l`` over the step), capped
        at the scenario's safety level ``k`` (``Scenario.safety_level``, default 1); row 0 the
        leader, then each follower; negative means the vehicle entered the ellipse. Below
        ``k`` the value is exact; exactly ``k`` means the vehicle never came below the safety
        level of that obstacle (the run tracks levels only near obstacles; how far above ``k``
        a vehicle stayed can be computed from the recorded positions with
        :meth:`Ellipse.level`). One column per obstacle while ``(q + 1)·m ≤ 2²⁰``; beyond that
        (memory stays O(q)) one column, the minimum over every obstacle: the row minima of the
        full table, bit for bit, so ``min_level.min()`` is the same safety figure either way.
    peak_control : numpy.ndarray, shape (q,)
        Peak ``|u|`` per follower over every step.
    control_energy : numpy.ndarray, shape (q,)
        ``∫ |u|² dt`` per follower.
    switches : numpy.ndarray of uint32, shape (q + 1,)
        Mode switches per vehicle, leader first.
    blocked : numpy.ndarray of bool, shape (q + 1,)
        Whether each vehicle was reported blocked, leader first.
    final_formation_error : float
        The formation error at the end time (computed also when nothing is recorded).
    policy : str
        The supervisor's policy used, ``"guarded"`` or ``"paper"``.
    dt, q, m : float, int, int
        The step and the numbers of followers and obstacles.
    scenario : Scenario or None
        The scenario that was run (saved with the result).

    Examples
    --------
    >>> import tvset
    >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=10.0, record_every=10)
    >>> r.t.shape, r.states.shape, r.leader.shape, r.modes.shape
    ((101,), (101, 2, 4), (101, 6), (101, 3))
    >>> r.min_level.shape
    (3, 3)
    >>> sorted(r.events[0])
    ['kind', 'obstacle', 't', 'vehicle']
    """

    __module__ = "tvset"

    t: np.ndarray
    states: np.ndarray
    leader: np.ndarray
    controls: np.ndarray
    modes: np.ndarray
    mode_obstacles: np.ndarray
    formation_error: np.ndarray
    min_level: np.ndarray
    peak_control: np.ndarray
    control_energy: np.ndarray
    switches: np.ndarray
    blocked: np.ndarray
    events: List[Dict[str, Any]]
    final_formation_error: float
    policy: str
    dt: float
    q: int
    m: int
    scenario: Optional[Scenario]

    def __init__(self, data: Mapping[str, Any], scenario: Optional[Scenario] = None) -> None:
        """Wraps the raw dict of :func:`simulate`'s binding (or of :meth:`to_dict`).

        Raises
        ------
        TypeError
            If ``data`` is not a mapping or ``scenario`` not a :class:`Scenario` (or None).
        ValueError
            Naming the first missing key or the first array whose shape does not fit ``q``
            and ``m``.
        """
        if not isinstance(data, Mapping):
            raise TypeError(f"data must be a dict of a result's arrays, got {type(data).__name__}")
        if scenario is not None and not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a tvset.Scenario or None, got {type(scenario).__name__}")
        missing = [k for k in (*_ARRAYS, "events", *_SCALARS) if k not in data]
        if missing:
            raise ValueError(f"data is missing {', '.join(repr(k) for k in missing)}")
        arrays: Dict[str, np.ndarray] = {}
        for name in _ARRAYS:
            try:
                arrays[name] = np.asarray(data[name]).astype(_DTYPES.get(name, np.float64), copy=False)
            except (TypeError, ValueError) as err:
                raise ValueError(f"data[{name!r}] is not a numeric array: {err}") from err
        try:
            q, m = _int_arg(data["q"], "data['q']"), _int_arg(data["m"], "data['m']")
            final = float(data["final_formation_error"])
            dt = float(data["dt"])
        except TypeError as err:
            raise ValueError(str(err)) from err
        if q < 0 or m < 0:
            raise ValueError(f"data['q'] and data['m'] must be >= 0, got {q} and {m}")
        _check_layout(arrays, q, m)
        for name, arr in arrays.items():
            setattr(self, name, arr)
        self.events = [dict(e) for e in data["events"]]
        self.final_formation_error = final
        self.policy = str(data["policy"])
        self.dt = dt
        self.q = q
        self.m = m
        self.scenario = scenario

    @classmethod
    def _of_binding(cls, data: Dict[str, Any], scenario: Optional[Scenario]) -> "SimResult":
        """The result of the binding's dict for one run (``simulate_arrays``,
        ``simulate_many_arrays``), whose values already have the types, dtypes and shapes that
        ``__init__`` converts to and checks (so the same attributes, the arrays the very same
        objects; ``tests/python/test_simulate.py``), and whose events no one else holds:
        taken as they are."""
        self = cls.__new__(cls)
        for name in _ARRAYS:
            setattr(self, name, data[name])
        self.events = data["events"]
        self.final_formation_error = data["final_formation_error"]
        self.policy = data["policy"]
        self.dt = data["dt"]
        self.q = data["q"]
        self.m = data["m"]
        self.scenario = scenario
        return self

    def __repr__(self) -> str:
        return (
            f"SimResult(n={len(self.t)}, q={self.q}, m={self.m}, policy={self.policy!r}, "
            f"t_end={float(self.t[-1]) if len(self.t) else float('nan')!r}, "
            f"events={len(self.events)}, final_formation_error={self.final_formation_error:.3g})"
        )

    def __eq__(self, other: object) -> bool:
        """Exact equality of every array, event and scalar (NaN equals NaN)."""
        if not isinstance(other, SimResult):
            return NotImplemented
        same_arrays = all(
            a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
            for a, b in ((getattr(self, k), getattr(other, k)) for k in _ARRAYS)
        )
        ffe = self.final_formation_error, other.final_formation_error
        return (
            same_arrays
            and self.events == other.events
            and (ffe[0] == ffe[1] or (np.isnan(ffe[0]) and np.isnan(ffe[1])))
            and (self.policy, self.dt, self.q, self.m) == (other.policy, other.dt, other.q, other.m)
            and self.scenario == other.scenario
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def t_end(self) -> float:
        """The last recorded time (NaN when nothing was recorded)."""
        return float(self.t[-1]) if len(self.t) else float("nan")

    def mode_names(self, vehicle: Union[str, int] = "leader") -> List[str]:
        """The mode of one vehicle at each recorded time, as names.

        Parameters
        ----------
        vehicle : "leader" or int
            The leader or a follower's index.

        Returns
        -------
        list of str
            One of :data:`MODE_NAMES` per recorded time.

        Examples
        --------
        >>> import tvset
        >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=1.0, record_every=50)
        >>> r.mode_names("leader")
        ['nominal', 'nominal', 'nominal']
        """
        if isinstance(vehicle, str) and vehicle == "leader":
            column = 0
        elif isinstance(vehicle, (int, np.integer)) and not isinstance(vehicle, (bool, np.bool_)):
            # (A negative index is an error, not Python's count from the end: -1 would
            # otherwise name the leader's column.)
            if not 0 <= int(vehicle) < self.q:
                raise IndexError(f"vehicle must be 'leader' or a follower index in [0, {self.q}), got {vehicle!r}")
            column = int(vehicle) + 1
        else:
            raise TypeError(
                f"vehicle must be 'leader' or a follower index (int), got {type(vehicle).__name__} {vehicle!r:.60}"
            )
        return [MODE_NAMES[c] for c in self.modes[:, column]]

    def summary(self, max_events: int = 40) -> str:
        """A plain-text report: the run, the event log, the minimum levels per vehicle and
        obstacle, and the final formation error.

        Parameters
        ----------
        max_events : int, optional
            The most events listed (default 40). A longer log lists its first
            ``max_events - k`` and its last ``k = min(10, max_events // 2)`` events, with a
            line counting those left out between them; ``0`` lists none.

        Returns
        -------
        str

        Examples
        --------
        >>> import tvset
        >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=5.0)
        >>> print(r.summary().splitlines()[0])
        scenario 'paper': 2 followers, 3 obstacles, policy guarded, dt = 0.01, t_end = 5
        """
        max_events = _int_arg(max_events, "max_events")
        if max_events < 0:
            raise ValueError(f"max_events must be >= 0, got {max_events}")
        lines: List[str] = []
        name = self.scenario.name if self.scenario is not None else None
        head = f"scenario {name!r}: " if name else ""
        t_text = f"{self.t_end:g}" if len(self.t) else "(nothing recorded)"
        lines.append(
            f"{head}{self.q} followers, {self.m} obstacles, policy {self.policy}, dt = {self.dt:g}, t_end = {t_text}"
        )
        lines.append("")
        lines.append(f"events ({len(self.events)}):")
        if self.events:
            lines.append(f"  {'t':>9}  {'vehicle':<12} {'event':<15} obstacle")
            shown: List[Optional[Dict[str, Any]]] = list(self.events)
            if len(shown) > max_events:
                tail = min(10, max_events // 2)
                head_n = max_events - tail
                skipped = len(shown) - head_n - tail
                shown = shown[:head_n] + [None] + (shown[-tail:] if tail else [])
            for e in shown:
                if e is None:
                    lines.append(f"  {'...':>9}  ({skipped} more events)")
                    continue
                lines.append(f"  {e['t']:9.2f}  {_vehicle_name(e['vehicle']):<12} {e['kind']:<15} {e['obstacle']}")
        else:
            lines.append("  (none)")
        lines.append("")
        k = self.scenario.safety_level if self.scenario is not None else None
        capped = f"; {k:g} = the safety level, never below it" if k is not None else ", capped at the safety level"
        lines.append(f"minimum level l (eq 14; < 0 means inside the avoidance ellipse{capped}):")
        vehicles = ["leader"] + [f"follower {i}" for i in range(self.q)]
        if self.m:
            per_obstacle = self.min_level.shape[1] == self.m
            names = [f"obstacle {j}" for j in range(self.m)] if per_obstacle else ["all obstacles"]
            cols = "".join(f"{name:>13}" for name in names)
            lines.append(f"  {'vehicle':<12}{cols}{'switches':>10}{'blocked':>9}")
            for v, row in enumerate(self.min_level):
                vals = "".join(f"{_level_text(x):>13}" for x in row)
                lines.append(f"  {vehicles[v]:<12}{vals}{int(self.switches[v]):>10}{str(bool(self.blocked[v])):>9}")
            worst = float(self.min_level.min())
            if worst >= 0.0:
                verdict = "no vehicle entered an avoidance ellipse"
            elif worst >= -_SAFETY_TOLERANCE:
                # (The paper's literal rules have no guarantee to be within.)
                verdict = (
                    "an ellipse grazed, within the safety guarantee's tolerance (l >= -1e-6)"
                    if self.policy == "guarded"
                    else "an ellipse grazed, by less than 1e-6"
                )
            else:
                verdict = "AN ELLIPSE WAS ENTERED"
            lines.append(f"  overall minimum {_level_text(worst)}: {verdict}")
        else:
            lines.append("  (no obstacles)")
        lines.append("")
        if self.q:
            peaks = ", ".join(f"{p:.3f}" for p in self.peak_control)
            energy = ", ".join(f"{e:.3f}" for e in self.control_energy)
            lines.append(f"peak |u| per follower: {peaks}")
            lines.append(f"control energy per follower: {energy}")
        lines.append(f"final formation error: {self.final_formation_error:.3e}")
        return "\n".join(lines)

    def save(self, path: PathLike) -> Path:
        """Writes the result to a ``.npz`` file (``numpy.savez_compressed``).

        Every array is stored as is; the events, the scalars and the scenario (as JSON) go
        into a 0-d string array named ``meta``, so the file loads without pickle and
        :func:`tvset.load` gives back an equal result.

        Parameters
        ----------
        path : str or os.PathLike
            The file; ``.npz`` is appended if missing (as numpy does).

        Returns
        -------
        pathlib.Path
            The file written.

        Raises
        ------
        TvsetIOError
            If the file cannot be written (also an ``OSError``).
        TypeError
            If ``path`` is not a ``str`` or ``os.PathLike``.

        Examples
        --------
        >>> import os, tempfile, tvset
        >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=2.0)
        >>> path = r.save(os.path.join(tempfile.mkdtemp(), "run"))
        >>> path.name
        'run.npz'
        >>> tvset.load(path) == r
        True
        """
        target = _path_arg(path)
        if target.suffix != ".npz":
            target = target.with_name(target.name + ".npz")
        meta = {
            "format": _FORMAT,
            "events": self.events,
            "final_formation_error": self.final_formation_error,
            "policy": self.policy,
            "dt": self.dt,
            "q": self.q,
            "m": self.m,
            "scenario": self.scenario.to_json() if self.scenario is not None else None,
        }
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        try:
            with open(target, "wb") as f:
                np.savez_compressed(f, meta=np.array(json.dumps(meta)), **arrays)
        except OSError as err:
            raise TvsetIOError(f"i/o error on `{target}`: {err.strerror or err}") from err
        return target

    def to_dict(self) -> Dict[str, Any]:
        """The result as a dict of its arrays, events and scalars (what :func:`simulate`'s
        binding returns), without the scenario.

        Returns
        -------
        dict
        """
        d: Dict[str, Any] = {name: getattr(self, name) for name in _ARRAYS}
        d.update(
            events=[dict(e) for e in self.events],
            final_formation_error=self.final_formation_error,
            policy=self.policy,
            dt=self.dt,
            q=self.q,
            m=self.m,
        )
        return d


def simulate(
    scenario: Scenario,
    t_end: Optional[float] = None,
    dt: Optional[float] = None,
    policy: Optional[str] = None,
    record_every: Optional[int] = None,
    parallel: bool = False,
    pair_levels: Optional[str] = None,
) -> SimResult:
    """Simulates a scenario: the leader, the followers under eq 11 and the avoidance supervisor.

    Fixed-step RK4 on ``[0, t_end]``; the whole run happens in Rust with the GIL released.

    Parameters
    ----------
    scenario : Scenario
        What to simulate.
    t_end : float, optional
        End time (``>= 0``); default the scenario's ``simulation.t_end``. The run takes
        ``n = round(t_end / dt)`` steps and ends at ``n·dt`` (``result.t[-1]``, within
        ``dt/2`` of ``t_end`` when ``t_end`` is not a multiple of ``dt``).
    dt : float, optional
        Step (``> 0``); default the scenario's ``simulation.dt``. The guarded policy's
        guarantees are tested for steps of 0.005 to 0.02 (the random-scenario suite) and hold
        on the paper preset up to 0.06; coarser steps are too coarse for the detection band
        (on the paper preset from 0.07 the leader still orbits at t = 80 and a follower is
        blocked, and from about 0.15 the minimum level drops below ``-1e-6``): check
        ``min_level``, ``blocked`` and the event log.
    policy : {"guarded", "paper"}, optional
        The supervisor's rules; default the scenario's ``avoidance.policy``. ``"paper"`` applies
        the paper's rules literally (vehicles can enter the ellipses); ``"guarded"`` keeps every
        vehicle outside them.
    record_every : int, optional
        Record every ``record_every``-th step and the last (``0``: record nothing; the
        metrics are still computed over every step); default the scenario's
        ``simulation.record_every``. A value of at least the number of steps
        (``round(t_end / dt)``) records the first and the last step only: the final states
        of a sweep at almost no cost.
    parallel : bool, optional
        Step the followers in parallel (bit-identical results).
    pair_levels : {"auto", "all", "per_vehicle"}, optional
        What ``min_level`` keeps. ``"all"``: the minimum level of every vehicle and obstacle,
        shape ``(q + 1, m)``. ``"per_vehicle"``: the minimum over the obstacles, shape
        ``(q + 1, 1)`` (the row minima of the full table, bit for bit; memory ``O(q + m)``).
        ``"auto"`` (default): ``"all"`` while ``(q + 1) * m <= 2**20``, else
        ``"per_vehicle"``.

    Returns
    -------
    SimResult

    Raises
    ------
    InvalidParameterError
        For an unknown policy or ``pair_levels``, ``dt <= 0``, ``t_end < 0``, a non-finite ``t_end`` or ``dt``,
        a negative ``record_every``, more than 1e12 steps, or recorded arrays that would need
        more than half of the machine's memory (checked before anything is allocated; also a
        ``ValueError``). The message names the parameter and the value.
    SimulationError
        If the run diverges (a non-finite or exploding state; also a ``RuntimeError``).
    TypeError
        If ``scenario`` is not a :class:`Scenario`, ``t_end`` or ``dt`` not a real number,
        ``record_every`` not an integer, ``policy`` or ``pair_levels`` not a str or
        ``parallel`` not a bool
        (booleans are not numbers here, as numeric arrays refuse bool dtypes).

    Notes
    -----
    The recorded arrays (``t``, ``states``, ``leader``, ``controls``, ``modes``,
    ``mode_obstacles``, ``formation_error``) are ordinary numpy arrays over buffers that
    tvset recycles: when numpy frees the last array or view of one, the buffer is kept (the
    last freed, up to 32 MB and 512 buffers of each dtype in all; also those of
    :func:`simulate_many`'s results) and a later run records into it, so a loop of runs does
    not page-fault its recording afresh each time (about a quarter of the paper preset's
    call). A buffer that any array or view still refers to is never reused; the
    results are the same bit for bit either way. :func:`recycled_buffers` reports the kept
    buffers and frees them with ``clear=True``.

    Examples
    --------
    >>> import numpy as np
    >>> import tvset
    >>> r = tvset.simulate(tvset.Scenario.paper())
    >>> float(r.t[-1]), r.states.shape
    (80.0, (8001, 2, 4))
    >>> bool(r.min_level.min() >= -1e-6), r.final_formation_error < 1e-6
    (True, True)
    >>> [e["kind"] for e in r.events if e["vehicle"] == "leader"]
    ['detected', 'reached_cycle', 'leaving', 'rejoined']
    """
    raw = _tvset.simulate_arrays(
        scenario,
        t_end=t_end,
        dt=dt,
        policy=policy,
        record_every=record_every,
        parallel=parallel,
        pair_levels=pair_levels,
    )
    return SimResult._of_binding(raw, scenario)


# The per-run arrays of a result, stacked along the records axis by BatchResult (the others
# are per-vehicle totals).
_PER_RECORD = ("t", "states", "leader", "controls", "modes", "mode_obstacles", "formation_error")


class BatchResult:
    """The results of many runs stacked into arrays with a leading scenario axis (returned by
    :func:`simulate_many` with ``stack=True``, or built from a list of :class:`SimResult`).

    With ``S`` scenarios, ``n`` recorded times, ``q`` followers and ``m`` obstacles (the same
    for every run), each array of :class:`SimResult` gains a first axis of length ``S``:

    Attributes
    ----------
    t : numpy.ndarray, shape (S, n)
    states : numpy.ndarray, shape (S, n, q, 4)
    leader : numpy.ndarray, shape (S, n, 6)
    controls : numpy.ndarray, shape (S, n, q, 2)
    modes : numpy.ndarray of uint8, shape (S, n, q + 1)
    mode_obstacles : numpy.ndarray of int32, shape (S, n, q + 1)
    formation_error : numpy.ndarray, shape (S, n)
    min_level : numpy.ndarray, shape (S, q + 1, m)
    peak_control, control_energy : numpy.ndarray, shape (S, q)
    switches : numpy.ndarray of uint32, shape (S, q + 1)
    blocked : numpy.ndarray of bool, shape (S, q + 1)
    final_formation_error, dt : numpy.ndarray, shape (S,)
    policy : list of str
        Each run's policy.
    events : list of list of dict
        Each run's event log (as :attr:`SimResult.events`).
    q, m : int
        The numbers of followers and obstacles (common to every run).
    scenarios : list of Scenario or None
        The scenarios run.

    ``len(batch)`` is ``S``; ``batch[i]`` is run ``i`` as a :class:`SimResult` (views into the
    stacked arrays), equal to what :func:`simulate` returns for it.

    Parameters
    ----------
    results : sequence of SimResult
        At least one result; all with the same ``q``, ``m`` and number of recorded times
        (same ``t_end``, ``dt`` and ``record_every``, or any that give as many records).

    Raises
    ------
    InvalidParameterError
        Naming the first result that does not fit the first one, and the field
        (``results[i].q``, ``results[i].m``, or ``results[i].t`` for the number of records),
        or for an empty sequence (also a ``ValueError``).
    TypeError
        If ``results`` is not a sequence of :class:`SimResult`.

    Examples
    --------
    >>> import tvset
    >>> s = tvset.Scenario.paper()
    >>> batch = tvset.simulate_many([s, s, s], t_end=2.0, record_every=10, stack=True)
    >>> len(batch), batch.states.shape, batch.min_level.shape
    (3, (3, 21, 2, 4), (3, 3, 3))
    >>> batch[1] == tvset.simulate(s, t_end=2.0, record_every=10)
    True
    >>> tvset.BatchResult(list(batch)).states.shape
    (3, 21, 2, 4)
    """

    __module__ = "tvset"

    t: np.ndarray
    states: np.ndarray
    leader: np.ndarray
    controls: np.ndarray
    modes: np.ndarray
    mode_obstacles: np.ndarray
    formation_error: np.ndarray
    min_level: np.ndarray
    peak_control: np.ndarray
    control_energy: np.ndarray
    switches: np.ndarray
    blocked: np.ndarray
    final_formation_error: np.ndarray
    dt: np.ndarray
    policy: List[str]
    events: List[List[Dict[str, Any]]]
    q: int
    m: int
    scenarios: List[Optional[Scenario]]

    def __init__(self, results: Sequence[SimResult]) -> None:
        self._fill(results, "results")

    def _fill(self, results: Sequence[SimResult], _name: str) -> None:
        """Stacks ``results``; errors call the sequence ``_name``."""
        if isinstance(results, (SimResult, str, bytes, Mapping)) or not hasattr(results, "__iter__"):
            raise TypeError(f"{_name} must be a sequence of tvset.SimResult, got {type(results).__name__}")
        items = list(results)
        for i, r in enumerate(items):
            if not isinstance(r, SimResult):
                raise TypeError(f"{_name}[{i}] must be a tvset.SimResult, got {type(r).__name__}")
        if not items:
            raise InvalidParameterError(
                f"invalid parameter `{_name}` = []: at least one result to stack (the shapes come from it)"
            )
        first = items[0]
        for i, r in enumerate(items[1:], start=1):
            for field, got, want, what in (
                ("q", r.q, first.q, "followers"),
                ("m", r.m, first.m, "obstacles"),
                ("t", len(r.t), len(first.t), "recorded times (set by t_end, dt and record_every)"),
            ):
                if got != want:
                    shown = f"{got} records" if field == "t" else str(got)
                    raise InvalidParameterError(
                        f"invalid parameter `{_name}[{i}].{field}` = {shown}: the same number of {what} "
                        f"as {_name}[0] ({want}) to stack the results; use the list form "
                        f"(stack=False) for runs of different shapes"
                    )
        for name in _ARRAYS:
            setattr(self, name, np.stack([getattr(r, name) for r in items]))
        self.final_formation_error = np.array([r.final_formation_error for r in items], dtype=np.float64)
        self.dt = np.array([r.dt for r in items], dtype=np.float64)
        self.policy = [r.policy for r in items]
        self.events = [[dict(e) for e in r.events] for r in items]
        self.q = first.q
        self.m = first.m
        self.scenarios = [r.scenario for r in items]

    @classmethod
    def _from_stacked(cls, raw: Mapping[str, Any], scenarios: List[Optional[Scenario]]) -> "BatchResult":
        """The batch of ``simulate_many_arrays(..., stack=True)``'s dict (arrays already stacked
        with their dtypes, a leading axis of ``len(scenarios)``)."""
        batch = cls.__new__(cls)
        for name in _ARRAYS:
            setattr(batch, name, raw[name])
        batch.final_formation_error = raw["final_formation_error"]
        batch.dt = raw["dt"]
        batch.policy = list(raw["policy"])
        batch.events = list(raw["events"])
        batch.q = int(raw["q"])
        batch.m = int(raw["m"])
        batch.scenarios = scenarios
        return batch

    def __len__(self) -> int:
        return len(self.scenarios)

    def __getitem__(self, i: int) -> SimResult:
        """Run ``i`` (negative indices count from the end) as a :class:`SimResult`."""
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"a BatchResult index must be an integer, got {type(i).__name__} {i!r:.60}")
        n = len(self)
        k = int(i) + n if i < 0 else int(i)
        if not 0 <= k < n:
            raise IndexError(f"run index {i} out of range for a batch of {n} runs")
        data: Dict[str, Any] = {name: getattr(self, name)[k] for name in _ARRAYS}
        data.update(
            events=self.events[k],
            final_formation_error=float(self.final_formation_error[k]),
            policy=self.policy[k],
            dt=float(self.dt[k]),
            q=self.q,
            m=self.m,
        )
        return SimResult(data, self.scenarios[k])

    def __iter__(self) -> Iterator[SimResult]:
        return (self[k] for k in range(len(self)))

    def __repr__(self) -> str:
        return f"BatchResult(runs={len(self)}, n={self.t.shape[1]}, q={self.q}, m={self.m})"

    __hash__ = None  # type: ignore[assignment]


class _StderrProgress:
    """``progress=True`` of :func:`simulate_many`: one line on stderr, ``done/total``, the
    elapsed time and an estimate of the time left; redrawn in place on a terminal, otherwise a
    line at most every 2 s (and the last one)."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self.last_line = -float("inf")

    def __call__(self, done: int, total: int) -> None:
        stream = sys.stderr
        now = time.perf_counter()
        elapsed = now - self.start
        if 0 < done < total:
            eta = f"{elapsed * (total - done) / done:.1f} s"
        else:
            eta = "0.0 s" if done >= total else "?"
        pct = 100.0 * done / total if total else 100.0
        line = f"tvset.simulate_many: {done}/{total} scenarios ({pct:.0f}%), elapsed {elapsed:.1f} s, ETA {eta}"
        tty = bool(getattr(stream, "isatty", lambda: False)())
        if tty:
            stream.write("\r" + line.ljust(78) + ("\n" if done >= total else ""))
        elif done >= total or now - self.last_line >= 2.0:
            stream.write(line + "\n")
            self.last_line = now
        stream.flush()


def _bool_arg(value: Any, name: str) -> bool:
    """``value`` as a ``bool``: a Python or numpy boolean (``np.True_``, or a 0-d bool array,
    as the binding takes for its bool arguments), else a ``TypeError`` naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or (
        isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind == "b"
    ):
        return bool(value)
    raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r:.60}")


def _progress_arg(progress: Any) -> Optional[Callable[[int, int], Any]]:
    if progress is None or progress is False:
        return None
    if progress is True:
        return _StderrProgress()
    if isinstance(progress, (bool, np.bool_)):
        return _StderrProgress() if progress else None
    if callable(progress):
        return progress  # type: ignore[no-any-return]
    raise TypeError(
        f"progress must be a bool or a callable progress(done, total), got {type(progress).__name__} {progress!r:.60}"
    )


def _record_count(scenario: Scenario, t_end: Any, dt: Any, record_every: Any) -> Optional[int]:
    """The number of records (``len(result.t)``) of a run of ``scenario`` with these options
    (its own where ``None``), as the simulator counts them (``_tvset.record_count``); ``None``
    for options the run itself refuses (it then reports them)."""
    try:
        return _tvset.record_count(scenario, t_end=t_end, dt=dt, record_every=record_every)
    except (TypeError, ValueError):
        return None


@overload
def simulate_many(
    scenarios: Iterable[Scenario],
    t_end: Optional[float] = ...,
    dt: Optional[float] = ...,
    policy: Optional[str] = ...,
    record_every: Optional[int] = ...,
    threads: Optional[int] = ...,
    return_errors: Literal[False] = ...,
    stack: Literal[False] = ...,
    progress: Union[bool, Callable[[int, int], Any]] = ...,
    pair_levels: Optional[str] = ...,
) -> List[SimResult]: ...


@overload
def simulate_many(
    scenarios: Iterable[Scenario],
    t_end: Optional[float] = ...,
    dt: Optional[float] = ...,
    policy: Optional[str] = ...,
    record_every: Optional[int] = ...,
    threads: Optional[int] = ...,
    return_errors: Literal[False] = ...,
    *,
    stack: Literal[True],
    progress: Union[bool, Callable[[int, int], Any]] = ...,
    pair_levels: Optional[str] = ...,
) -> "BatchResult": ...


@overload
def simulate_many(
    scenarios: Iterable[Scenario],
    t_end: Optional[float] = ...,
    dt: Optional[float] = ...,
    policy: Optional[str] = ...,
    record_every: Optional[int] = ...,
    threads: Optional[int] = ...,
    *,
    return_errors: Literal[True],
    stack: Literal[False] = ...,
    progress: Union[bool, Callable[[int, int], Any]] = ...,
    pair_levels: Optional[str] = ...,
) -> List[Union[SimResult, Exception]]: ...


@overload
def simulate_many(
    scenarios: Iterable[Scenario],
    t_end: Optional[float] = ...,
    dt: Optional[float] = ...,
    policy: Optional[str] = ...,
    record_every: Optional[int] = ...,
    threads: Optional[int] = ...,
    return_errors: bool = ...,
    stack: bool = ...,
    progress: Union[bool, Callable[[int, int], Any]] = ...,
    pair_levels: Optional[str] = ...,
) -> Union[List[SimResult], List[Union[SimResult, Exception]], "BatchResult"]: ...


def simulate_many(
    scenarios: Iterable[Scenario],
    t_end: Optional[float] = None,
    dt: Optional[float] = None,
    policy: Optional[str] = None,
    record_every: Optional[int] = None,
    threads: Optional[int] = None,
    return_errors: bool = False,
    stack: bool = False,
    progress: Union[bool, Callable[[int, int], Any]] = False,
    pair_levels: Optional[str] = None,
) -> Union[List[SimResult], List[Union[SimResult, Exception]], "BatchResult"]:
    """Simulates many scenarios at once (Monte Carlo over initial states, gains, obstacles),
    spread over ``threads`` threads with the GIL released.

    Each result is bit for bit what :func:`simulate` returns for that scenario alone (each
    scenario runs sequentially inside; the scenarios run in parallel). Ctrl-C cancels the
    batch: the scenarios not yet started are skipped, the running ones finish, and
    ``KeyboardInterrupt`` is raised.

    Parameters
    ----------
    scenarios : sequence (or any iterable, read once) of Scenario
        What to simulate.
    t_end, dt, policy, record_every : optional
        As for :func:`simulate`; ``None`` takes each scenario's own value.
    pair_levels : {"auto", "all", "per_vehicle"}, optional
        As for :func:`simulate` (default ``"auto"``).
    threads : int, optional
        Threads to use (``>= 1``); default one per core.
    return_errors : bool, optional
        ``False`` (default): the first failing scenario raises its error, the message
        prefixed with ``scenarios[i]:``. ``True``: a failing scenario's slot holds its
        exception object instead, and the others are still returned (list form only).
    stack : bool, optional
        ``False`` (default): a list with one :class:`SimResult` per scenario. ``True``: one
        :class:`BatchResult` whose arrays have a leading axis of ``len(scenarios)``; every run
        must then have the same numbers of followers, obstacles and recorded times. Each run's
        rows are copied into the stacked arrays as it finishes, and the next run records into
        its buffers; like :func:`simulate`'s, the stacked recorded arrays are C-contiguous,
        writable views over buffers that tvset recycles once freed (see :func:`simulate`,
        Notes).
    progress : bool or callable, optional
        ``False`` (default): quiet. ``True``: a progress line on stderr (scenarios done of the
        total, elapsed time, estimated time left). A callable: called as
        ``progress(done, total)`` from the calling thread, about every 0.1 s while ``done``
        grows and once at the end with ``done == total``; ``done`` never decreases. An
        exception it raises cancels the batch (as Ctrl-C) and propagates.

    Returns
    -------
    list of SimResult, or BatchResult
        In the order of ``scenarios`` (with exception objects for failures if
        ``return_errors``); a :class:`BatchResult` if ``stack``.

    Raises
    ------
    TypeError
        If ``scenarios`` is not a sequence of :class:`Scenario` (naming the first bad item),
        ``stack`` or ``return_errors`` is not a bool, ``progress`` neither a bool nor a
        callable, or an option has the wrong type (as :func:`simulate`).
    InvalidParameterError, SimulationError, ScenarioError
        As :func:`simulate`, for the first failing scenario (unless ``return_errors``).
        With ``stack``: an ``InvalidParameterError`` naming the first scenario whose shape
        differs from the first one's and the field (``scenarios[i].q``, ``.m``, or ``.t``
        for the number of records), before any run starts; for an empty batch, or with
        ``return_errors=True``.
    KeyboardInterrupt
        On Ctrl-C during the batch.

    Examples
    --------
    >>> import tvset
    >>> s = tvset.Scenario.paper()
    >>> many = tvset.simulate_many([s, s], t_end=2.0, threads=2)
    >>> many[0] == many[1] == tvset.simulate(s, t_end=2.0)
    True
    >>> seen = []
    >>> batch = tvset.simulate_many([s] * 4, t_end=2.0, stack=True, progress=lambda d, n: seen.append((d, n)))
    >>> batch.states.shape, seen[-1]
    ((4, 201, 2, 4), (4, 4))
    """
    return_errors = _bool_arg(return_errors, "return_errors")
    if not isinstance(scenarios, (list, tuple)):
        # Any other iterable (a generator, a map) is read once, here: the runs and the results
        # below both need the items.
        if isinstance(scenarios, (str, bytes, Scenario)) or not isinstance(scenarios, Iterable):
            raise TypeError(f"scenarios must be a sequence of tvset.Scenario, got {type(scenarios).__name__}")
        scenarios = list(scenarios)
    stack = _bool_arg(stack, "stack")
    callback = _progress_arg(progress)
    if stack and return_errors:
        raise InvalidParameterError(
            "invalid parameter `return_errors` = True: False with stack=True (a failed run has "
            "no arrays to stack; use the list form to collect failures)"
        )
    if stack and all(isinstance(s, Scenario) for s in scenarios):
        # The shapes, before running: followers, obstacles, and the number of records where the
        # options are plain numbers (else the runs report them; the stacking checks again).
        def records(s: Scenario) -> Optional[int]:
            return _record_count(s, t_end, dt, record_every)

        first = records(scenarios[0]) if scenarios else None
        for i, s in enumerate(scenarios[1:], start=1):
            for field, got, want, what in (
                ("q", s.n_followers, scenarios[0].n_followers, "followers"),
                ("m", s.n_obstacles, scenarios[0].n_obstacles, "obstacles"),
                ("t", records(s), first, "recorded times (set by t_end, dt and record_every)"),
            ):
                if got is not None and want is not None and got != want:
                    shown = f"{got} records" if field == "t" else str(got)
                    raise InvalidParameterError(
                        f"invalid parameter `scenarios[{i}].{field}` = {shown}: the same number of {what} "
                        f"as scenarios[0] ({want}) to stack the results; use the list form "
                        f"(stack=False) for runs of different shapes"
                    )
    if stack and not scenarios:
        raise InvalidParameterError(
            "invalid parameter `scenarios` = []: at least one scenario to stack (the shapes come from it)"
        )
    common: Dict[str, Any] = dict(
        t_end=t_end,
        dt=dt,
        policy=policy,
        record_every=record_every,
        threads=threads,
        progress=callback,
        pair_levels=pair_levels,
    )
    if stack:
        # Stacked by the binding, run by run as the runs finish.
        stacked = _tvset.simulate_many_arrays(scenarios, stack=True, **common)
        failed = stacked.pop("error")
        if failed is not None:
            i, entry = failed
            raise type(entry)(f"scenarios[{i}]: {entry}") from entry
        return BatchResult._from_stacked(stacked, list(scenarios))
    raw = _tvset.simulate_many_arrays(scenarios, **common)
    out: List[Any] = []
    for i, (entry, scenario) in enumerate(zip(raw, scenarios)):
        if isinstance(entry, BaseException):
            if not return_errors:
                raise type(entry)(f"scenarios[{i}]: {entry}") from entry
            out.append(entry)
        else:
            out.append(SimResult._of_binding(entry, scenario))
    return out


# The first bytes of a zip archive (an .npz file; an empty archive starts with its end record).
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")


def load(path: PathLike) -> SimResult:
    """Reads a result written by :meth:`SimResult.save`.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.npz`` file. A path without the ``.npz`` suffix that names no file is read with
        it, as :meth:`SimResult.save` appends it (``load("run")`` reads what ``save("run")``
        wrote, ``run.npz``).

    Returns
    -------
    SimResult
        Equal (``==``) to the one saved.

    Raises
    ------
    TvsetIOError
        If the file cannot be read or is not a saved result (also an ``OSError``); the
        message names the file.
    TypeError
        If ``path`` is not a ``str`` or ``os.PathLike``.

    Examples
    --------
    >>> import os, tempfile, tvset
    >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=1.0)
    >>> tvset.load(r.save(os.path.join(tempfile.mkdtemp(), "r.npz"))).events == r.events
    True
    """
    source = _path_arg(path)
    try:
        if source.suffix != ".npz" and not source.exists():
            with_suffix = source.with_name(source.name + ".npz")
            if with_suffix.exists():
                source = with_suffix
        with open(source, "rb") as f:
            # (numpy reads anything but an archive or an .npy file as a pickle, and its refusal
            # suggests unpickling it.)
            if f.read(4) not in _ZIP_MAGIC:
                raise TvsetIOError(f"i/o error on `{source}`: not a saved tvset result (not an .npz archive)")
            f.seek(0)
            with np.load(f, allow_pickle=False) as npz:
                if "meta" not in npz.files:
                    raise TvsetIOError(f"i/o error on `{source}`: not a saved tvset result (no `meta` entry)")
                meta = json.loads(str(npz["meta"][()]))
                if meta.get("format") != _FORMAT:
                    raise TvsetIOError(f"i/o error on `{source}`: unsupported format {meta.get('format')!r}")
                missing = [name for name in _ARRAYS if name not in npz.files]
                if missing:
                    raise TvsetIOError(f"i/o error on `{source}`: missing arrays {', '.join(missing)}")
                data: Dict[str, Any] = {name: npz[name] for name in _ARRAYS}
        if not isinstance(meta, dict):
            raise ValueError("`meta` is not a JSON object")
        data.update({k: meta[k] for k in ("events", *_SCALARS)})
        scenario = Scenario.from_json(meta["scenario"]) if meta.get("scenario") is not None else None
        return SimResult(data, scenario)
    except TvsetIOError:
        raise
    except OSError as err:
        raise TvsetIOError(f"i/o error on `{source}`: {err.strerror or err}") from err
    except (ValueError, KeyError, TypeError, EOFError, json.JSONDecodeError) as err:
        # ValueError covers a bad zip, a ScenarioError in `meta` and inconsistent shapes.
        raise TvsetIOError(f"i/o error on `{source}`: not a saved tvset result ({err})") from err


simulate.__module__ = "tvset"
simulate_many.__module__ = "tvset"
BatchResult.__module__ = "tvset"
load.__module__ = "tvset"
