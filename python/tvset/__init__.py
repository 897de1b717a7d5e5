"""tvset: multi-vehicle formation control with obstacle avoidance via stabilization of
time-varying sets.

After Ghorbanian, Nersesov & Ashrafiuon, *Obstacle Avoidance in Multi-Vehicle Coordinated
Motion via Stabilization of Time-Varying Sets*; equation numbers in the documentation are the
paper's. Arrays go in as anything numpy can convert (lists, float32, integer dtypes,
non-contiguous and Fortran-ordered slices) and come out as float64 numpy arrays; batches of
points are ``(N, 2)`` arrays, and a single ``(2,)`` point gives an unbatched result.

Bad input raises, naming the argument (and the value or index): a wrong shape a
``ValueError``; a wrong dtype (bool, complex, object, str) or a wrong type (``None``, a str
for a number, a bool for a number or an integer) a ``TypeError``; NaN, ±inf, values out of
domain, sizes that would not fit in memory, and finite input whose result would overflow
float64 an :class:`InvalidParameterError` (also a ``ValueError``). Integer scalars and integer
arrays are accepted and converted to float64. ``docs/bad_inputs.md`` (section "Python") has the table.

* :class:`Ellipse` -- the level function ``l`` of eq 14 and the segment test.
* :class:`LimitCycle` -- the vector field of eqs 16/20 whose stable limit cycle is an ellipse.
* :class:`Quintic` -- the quintic transition curves of eq 35.
* :class:`FormationController` -- the universal formula of eq 11 for the double-integrator
  formation of eqs 23-33.
* :class:`Scenario` -- scenario files (JSON/TOML) and the paper's scenario
  (:meth:`Scenario.paper`).
* :func:`simulate` -- runs a scenario (leader, followers, avoidance supervisor) and returns a
  :class:`SimResult` of numpy arrays; :meth:`SimResult.save` and :func:`load` store it in
  ``.npz`` files. :func:`simulate_many` runs many scenarios on all cores (a list of results,
  or with ``stack=True`` one :class:`BatchResult` of stacked arrays; ``progress=True`` for a
  progress line on stderr).
* :class:`Onboard` -- the same supervised controller for real vehicles: fed measured states
  once per control period, it returns the controls to hold (``Onboard(s).control(states)``).
* :func:`instruction_set` -- the SIMD instruction set the simulator's vector loop runs on
  (chosen at run time; results are the same bit for bit on every one).
* :func:`recycled_buffers` -- the recording buffers kept for later runs (``clear=True``
  frees them).
* :mod:`tvset.plot` -- the paper's figures and an animation (needs ``pip install tvset[plot]``).
* ``python -m tvset`` -- the command line (``run``, ``validate``, ``fit``).
* :class:`TvsetError` and its subclasses -- every error raised on purpose.

Examples
--------
>>> import numpy as np
>>> import tvset
>>> obstacle = tvset.Ellipse(center=[-15.0, 0.0], a=2.0, b=4.0, phi=-0.8)
>>> cycle = tvset.LimitCycle(obstacle, omega=-0.75)
>>> points = np.array([[-10.0, 3.0], [-15.0, 0.5]])
>>> obstacle.contains(points).tolist()
[False, True]
>>> velocities = cycle.field(points)             # (N, 2)
>>> velocities.shape, cycle.jacobian(points).shape
((2, 2), (2, 2, 2))
>>> ctrl = tvset.FormationController(gamma=0.2, c0=0.2)
>>> u = ctrl.control([-20.0, -2.0, -1.0, -2.0], [-5.0, 7.0, 1.0, 0.6],
...                  [1.0, 0.6, 0.0, 0.0], [0.0, 0.0])
>>> u.shape
(2,)
>>> result = tvset.simulate(tvset.Scenario.paper(), t_end=20.0)
>>> result.states.shape                          # (n, q, 4)
(2001, 2, 4)
>>> try:
...     tvset.FormationController(gamma=1.5)
... except tvset.InvalidParameterError as err:
...     print(err)
invalid parameter `gamma` = 1.5: a decay rate in (0, 1] (eq 32 holds only there)
"""

from __future__ import annotations

from ._errors import (
    InvalidParameterError,
    ScenarioError,
    SimulationError,
    TvsetError,
    TvsetIOError,
)
from ._result import BatchResult, SimResult, load, simulate, simulate_many
from ._tvset import (
    EVENT_KINDS,
    MODE_NAMES,
    Ellipse,
    FormationController,
    LimitCycle,
    Onboard,
    Quintic,
    Scenario,
    __version__,
    instruction_set,
    recycled_buffers,
)

__all__ = [
    "__version__",
    "Ellipse",
    "LimitCycle",
    "Quintic",
    "FormationController",
    "Scenario",
    "Onboard",
    "simulate",
    "simulate_many",
    "instruction_set",
    "recycled_buffers",
    "SimResult",
    "BatchResult",
    "load",
    "MODE_NAMES",
    "EVENT_KINDS",
    "TvsetError",
    "InvalidParameterError",
    "ScenarioError",
    "SimulationError",
    "TvsetIOError",
]
