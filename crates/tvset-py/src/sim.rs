//! `tvset.Scenario` (scenario files, the paper preset) and the simulator.
//!
//! [`simulate_arrays`] runs `tvset_core::sim::simulate_with_buffers` with the GIL released
//! and hands the result back as a dict of numpy arrays over the recording's own buffers (not
//! copied; [`recycle`] takes them back once numpy frees them); the pure-Python
//! `tvset.simulate` wraps that dict into a `tvset.SimResult`. [`simulate_many_arrays`] does
//! the same for a batch, or stacks it ([`crate::stack`]).

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyTypeError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyCFunction, PyDict, PyList, PyString, PyTuple};
use tvset_core::batch::{simulate_many_into, BatchHooks};
use tvset_core::path::Path as _;
use tvset_core::scenario::Scenario as CoreScenario;
use tvset_core::sim::{simulate_with_buffers, PairLevels, SimOptions, SimResult};
use tvset_core::supervisor::{Event, EventKind, ModeKind, Policy};
use tvset_core::{Error, VehicleId};

use crate::arrays::{
    bool_arg, bool_array, check_alloc, check_bytes, check_results, f64_array, integer, not_a, opt_real,
    readonly_f64_array, scalar_or_vector, short_repr, type_name, typed_array,
};
use crate::errors::{core, PyTvsetError};
use crate::recycle;
use crate::stack::Stack;

/// The largest scenario file [`Scenario::load`] reads (64 MiB): a scenario is a few kilobytes;
/// anything far larger (`/dev/zero`, a video) is refused before it fills the memory.
const MAX_SCENARIO_FILE: u64 = 64 << 20;

/// A core error about the file `path` as a Python exception of the same class, its message
/// prefixed with the file (`in `x.json`: scenario error at `followers[0]`: ...`).
fn in_file(py: Python<'_>, path: &Path, e: Error) -> PyErr {
    let already_named = matches!(e, Error::Io { .. });
    let msg = crate::errors::message(&e);
    let err: PyErr = PyTvsetError(e).into();
    if already_named {
        return err;
    }
    PyErr::from_type(err.get_type(py), format!("in `{}`: {msg}", path.display()))
}

/// A `str` argument named `text`; anything else is a `TypeError` naming it.
fn text_arg(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    match obj.cast::<PyString>() {
        Ok(s) => Ok(s.to_cow()?.into_owned()),
        Err(_) => Err(not_a(obj, "text", "a str")),
    }
}

fn read_scenario_file(path: &Path) -> Result<String, Error> {
    let io = |message: String| Error::Io { path: path.display().to_string(), message };
    let mut file = std::fs::File::open(path).map_err(|e| io(e.to_string()))?;
    let meta = file.metadata().map_err(|e| io(e.to_string()))?;
    if meta.is_dir() {
        return Err(io("is a directory, not a scenario file".to_owned()));
    }
    let mut bytes = Vec::new();
    (&mut file).take(MAX_SCENARIO_FILE + 1).read_to_end(&mut bytes).map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > MAX_SCENARIO_FILE {
        return Err(io(format!("larger than {} MiB, not a scenario file", MAX_SCENARIO_FILE >> 20)));
    }
    String::from_utf8(bytes)
        .map_err(|e| io(format!("not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to())))
}
use crate::geometry::{Ellipse, LimitCycle};

/// A complete scenario: the leader's path, the followers, the controller, the obstacles, the
/// avoidance supervisor's settings and the default run options.
///
/// Build one with :meth:`Scenario.paper`, :meth:`Scenario.from_json`,
/// :meth:`Scenario.from_toml`, :meth:`Scenario.load` or :meth:`Scenario.from_dict`; every
/// constructor validates, so a ``Scenario`` object is always simulable. The schema is the
/// Rust one (unknown fields are rejected; errors name the field's path)::
///
///     {
///       "name": "optional",
///       "leader": {"path": {"kind": "sinusoid", "speed": 1.0, "amplitude": 2.0, "frequency": 0.3}},
///       "followers": [{"offset": [-5, 7], "initial_state": [-20, -2, -1, -2]}],
///       "controller": {"gamma": 0.2, "c0": 0.2},
///       "obstacles": [{"center": [-15, 0], "a": 2, "b": 4, "phi": -0.8, "omega": -0.75}],
///       "avoidance": {"policy": "guarded", "safety_level": 1.0, "transition_in": 1.0,
///                     "transition_out": 2.0, "max_revolutions": 2.0, "lookahead": 6.0,
///                     "emergency_time": 1.0},
///       "simulation": {"t_end": 80.0, "dt": 0.01, "record_every": 1}
///     }
///
/// Only the sections ``leader`` and ``followers`` are required: ``controller``,
/// ``avoidance`` and ``simulation`` may be left out, whole or field by field, for the defaults
/// given below (the paper's values, or for the supervisor the reference implementation's), and
/// ``obstacles`` for none; a path's, a follower's and an obstacle's fields are required but
/// where a default is given. Times are in seconds, lengths in the scenario's unit.
///
/// * ``leader.path.kind``: ``"sinusoid"`` (``origin`` ``[0, 0]``, ``speed`` 1, ``amplitude`` 2,
///   ``frequency`` 0.3: ``x = x0 + speed·t``, ``y = y0 + amplitude·sin(frequency·t)``),
///   ``"line"`` (``start``, ``velocity``) or ``"waypoints"`` (``times``, ``points``: a natural
///   cubic spline through them; after the last time the leader goes on in a straight line at
///   the spline's final velocity, before the first it comes along the line of its initial
///   one).
/// * ``followers[i]``: ``offset`` ``[l_x, l_y]`` from the leader (eq 28) and
///   ``initial_state`` ``[x, y, ẋ, ẏ]``.
/// * ``controller``: ``gamma`` in (0, 1], the guaranteed decay rate of ``V`` (eq 32), and
///   ``c0`` > 0, the extra damping of eq 11.
/// * ``obstacles[i]``: ``center``, semi-axes ``a`` and ``b`` (> 0), orientation ``phi`` (rad,
///   default 0), and the limit cycle's rotation: ``omega`` (rad/s, non-zero, > 0
///   counter-clockwise), or a magnitude (``omega`` > 0 or a mean ``speed`` along the cycle)
///   with ``direction`` ``"ccw"``, ``"cw"`` or ``"auto"`` (the side picked per vehicle and
///   encounter; ``speed`` alone means ``"auto"``).
/// * ``avoidance``: ``policy`` (``"guarded"``, the default, keeps the safety, no-chattering
///   and liveness guarantees; ``"paper"`` the paper's literal rules); ``safety_level`` ``k``
///   > 0 (a vehicle detects an obstacle inside its level ``l < k``, eq 14); ``transition_in``
///   and ``transition_out``, the durations of the quintics onto the cycle and back to the
///   formation (eq 35); ``max_revolutions``, the full turns on one obstacle's cycle after
///   which a vehicle is reported blocked (an event and ``SimResult.blocked``);
///   ``lookahead`` (>= ``transition_out``), how far ahead the formation target must be
///   clear of the obstacle before a guarded exit; ``emergency_time``, within which a just-left
///   obstacle in the velocity's way is detected again.
/// * ``simulation``: the defaults of :func:`tvset.simulate`'s ``t_end``, ``dt`` and
///   ``record_every`` (0 records nothing).
///
/// Raises
/// ------
/// ScenarioError
///     From the constructors, for malformed or inconsistent input (the message names the
///     field's path, e.g. ``followers[0].initial_state``), overlapping avoidance ellipses or a
///     vehicle starting inside one (also a ``ValueError``).
///
/// Examples
/// --------
/// >>> import tvset
/// >>> s = tvset.Scenario.paper()
/// >>> s
/// Scenario(name='paper', followers=2, obstacles=3, policy='guarded')
/// >>> s.n_followers, s.n_obstacles, s.safety_level
/// (2, 3, 1.0)
/// >>> tvset.Scenario.from_json(s.to_json()) == s
/// True
/// >>> s.obstacles[0]
/// {'center': [-15.0, 0.0], 'a': 2.0, 'b': 4.0, 'phi': -0.8, 'omega': -0.75, 'speed': None, 'direction': None}
#[pyclass(frozen, eq, module = "tvset", name = "Scenario")]
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub(crate) inner: CoreScenario,
}

#[pymethods]
impl Scenario {
    /// The paper's scenario (its Section IV; SPEC §7).
    ///
    /// Two followers with offsets ``(−5, 7)`` and ``(−12, 0)``, ``c0 = 0.2``, ``γ = 1/5``,
    /// ``η10 = [−20, −2, −1, −2]``, ``η20 = [−1, −10, 3, −2]``; the leader on ``x_L = t``,
    /// ``y_L = 2 sin(0.3 t)``; three obstacles, all seen by every vehicle. The supervisor uses
    /// its defaults (safety level ``k = 1``, transitions of 1 s in and 2 s out) and the run
    /// covers ``t ∈ [0, 80]`` at ``dt = 0.01``.
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> tvset.Scenario.paper().offsets.tolist()
    /// [[-5.0, 7.0], [-12.0, 0.0]]
    #[staticmethod]
    fn paper() -> Self {
        Scenario { inner: CoreScenario::paper() }
    }

    /// A square grid formation for benchmarks and scaling studies: ``q`` followers behind a
    /// leader on the line ``x_L = t``, ``y_L = 0``, and ``m`` obstacles in their rows (the
    /// scenario of the Rust benchmarks, ``Scenario::grid``).
    ///
    /// The grid has ``ceil(sqrt(q))`` columns at spacing 4; each follower starts near its slot
    /// with a deterministic jitter (at most ±0.15 in position, ±0.1 in velocity around
    /// ``(1, 0)``). Obstacle ``j`` (semi-axes 0.6 and 0.9) sits 2 ahead of follower
    /// ``j * (q // m)``. The controller and the supervisor are :meth:`paper`'s.
    ///
    /// Parameters
    /// ----------
    /// q : int
    ///     Followers, ``1 <= q <= 10_000_000``.
    /// m : int, optional
    ///     Obstacles, ``0 <= m <= q`` (default 0).
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Raises
    /// ------
    /// InvalidParameterError
    ///     For ``q`` or ``m`` out of range (naming it and the value; also a ``ValueError``).
    /// TypeError
    ///     If ``q`` or ``m`` is not an integer.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> s = tvset.Scenario.grid(100, 10)
    /// >>> s.n_followers, s.n_obstacles
    /// (100, 10)
    #[staticmethod]
    #[pyo3(signature = (q, m = None), text_signature = "(q, m=0)")]
    fn grid(q: &Bound<'_, PyAny>, m: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        const MAX_Q: i64 = 10_000_000;
        let q_expected = format!("a number of followers from 1 to {MAX_Q}");
        let qn = integer(q, "q", &q_expected)?;
        if !(1..=MAX_Q).contains(&qn) {
            return Err(invalid("q", qn, &q_expected));
        }
        let m_expected = format!("a number of obstacles from 0 to q = {qn}");
        let mn = match m {
            Some(m) if !m.is_none() => integer(m, "m", &m_expected)?,
            _ => 0,
        };
        if !(0..=qn).contains(&mn) {
            return Err(invalid("m", mn, &m_expected));
        }
        Ok(Scenario { inner: CoreScenario::grid(qn as usize, mn as usize) })
    }

    /// Parses and validates a scenario in JSON.
    ///
    /// Parameters
    /// ----------
    /// text : str
    ///     The JSON document.
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Raises
    /// ------
    /// ScenarioError
    ///     Naming the field's path (``obstacles[0].a``) or the line and column of a syntax error.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> s = tvset.Scenario.from_json('''{"leader": {"path": {"kind": "line",
    /// ...     "start": [0, 0], "velocity": [1, 0]}},
    /// ...     "followers": [{"offset": [-2, 0], "initial_state": [0, 1, 0, 0]}]}''')
    /// >>> s.n_followers, s.n_obstacles
    /// (1, 0)
    /// >>> try:
    /// ...     tvset.Scenario.from_json('{"leader": {}, "followers": []}')
    /// ... except tvset.ScenarioError as err:
    /// ...     print(err)
    /// scenario error at `leader`: missing field `path` at line 1 column ...
    #[staticmethod]
    fn from_json(py: Python<'_>, text: &Bound<'_, PyAny>) -> PyResult<Self> {
        let text = text_arg(text)?;
        Ok(Scenario { inner: core(py.detach(|| CoreScenario::from_json(&text)))? })
    }

    /// Parses and validates a scenario in TOML (the same schema as JSON).
    ///
    /// Parameters
    /// ----------
    /// text : str
    ///     The TOML document.
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Raises
    /// ------
    /// ScenarioError
    ///     Naming the field's path.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> s = tvset.Scenario.paper()
    /// >>> tvset.Scenario.from_toml(s.to_toml()) == s
    /// True
    #[staticmethod]
    fn from_toml(py: Python<'_>, text: &Bound<'_, PyAny>) -> PyResult<Self> {
        let text = text_arg(text)?;
        Ok(Scenario { inner: core(py.detach(|| CoreScenario::from_toml(&text)))? })
    }

    /// Reads and validates a scenario file: ``.toml`` as TOML, anything else as JSON.
    ///
    /// Parameters
    /// ----------
    /// path : str or os.PathLike
    ///     The file.
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Raises
    /// ------
    /// TvsetIOError
    ///     If the file cannot be read (also an ``OSError``).
    /// ScenarioError
    ///     As :meth:`from_json`.
    ///
    /// Examples
    /// --------
    /// >>> import os, tempfile, tvset
    /// >>> path = os.path.join(tempfile.mkdtemp(), "paper.toml")
    /// >>> with open(path, "w") as f:
    /// ...     _ = f.write(tvset.Scenario.paper().to_toml())
    /// >>> tvset.Scenario.load(path).name
    /// 'paper'
    #[staticmethod]
    fn load(py: Python<'_>, path: &Bound<'_, PyAny>) -> PyResult<Self> {
        let not_bytes = if path.is_instance_of::<pyo3::types::PyBytes>() { Err(()) } else { Ok(()) };
        let path: PathBuf = not_bytes
            .and_then(|()| path.extract().map_err(|_| ()))
            .map_err(|()| not_a(path, "path", "a str or os.PathLike"))?;
        let parsed = py.detach(|| {
            let text = read_scenario_file(&path)?;
            CoreScenario::from_file_text(&path, &text)
        });
        parsed.map(|inner| Scenario { inner }).map_err(|e| in_file(py, &path, e))
    }

    /// Builds a scenario from a dict of the JSON schema (e.g. one from :meth:`to_dict`).
    ///
    /// Parameters
    /// ----------
    /// data : dict
    ///     The scenario as plain Python data (dicts, lists, numbers, strings).
    ///
    /// Returns
    /// -------
    /// Scenario
    ///
    /// Raises
    /// ------
    /// ScenarioError
    ///     As :meth:`from_json`.
    /// TypeError
    ///     If ``data`` cannot be written as JSON.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> d = tvset.Scenario.paper().to_dict()
    /// >>> d["avoidance"]["policy"] = "paper"
    /// >>> tvset.Scenario.from_dict(d).policy
    /// 'paper'
    #[staticmethod]
    fn from_dict(py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<Self> {
        if !data.is_instance_of::<PyDict>() {
            return Err(not_a(data, "data", "a dict"));
        }
        // JSON has no NaN or infinity: name the first one by its path, as TOML's validation does.
        // (`data` is a dict, so the path names at least one key.)
        if let Some((path, value)) = first_non_finite(data, String::new())? {
            let message = match value {
                NonFinite::Float(v) => format!("non-finite value {v}"),
                NonFinite::Int(bits) => {
                    format!("number out of range: an integer of {bits} bits, beyond float64 (about 1.8e308, 1024 bits)")
                }
            };
            return Err(PyTvsetError(Error::Scenario { path, message }).into());
        }
        let json = py.import(intern!(py, "json"))?;
        // numpy arrays and scalars become lists and numbers; anything else is refused by name.
        let default = PyCFunction::new_closure(py, None, None, |args, _kwargs| -> PyResult<Py<PyAny>> {
            let obj = args.get_item(0)?;
            if obj.hasattr(intern!(args.py(), "tolist"))? {
                return Ok(obj.call_method0(intern!(args.py(), "tolist"))?.unbind());
            }
            Err(PyTypeError::new_err(format!(
                "data must hold only dicts, lists, numbers, strings and numpy arrays, got {} {}",
                type_name(&obj),
                short_repr(&obj)
            )))
        })?;
        let kwargs = PyDict::new(py);
        kwargs.set_item(intern!(py, "default"), default)?;
        let text: String = json
            .call_method(intern!(py, "dumps"), (data,), Some(&kwargs))
            .map_err(|e| {
                if e.is_instance_of::<PyTypeError>(py) && e.value(py).to_string().starts_with("data must") {
                    e
                } else {
                    PyTypeError::new_err(format!("data cannot be written as JSON: {}", e.value(py)))
                }
            })?
            .extract()?;
        Ok(Scenario { inner: core(py.detach(|| CoreScenario::from_json_data(&text)))? })
    }

    /// The scenario as pretty-printed JSON (every field, defaults included).
    ///
    /// Returns
    /// -------
    /// str
    ///
    /// Examples
    /// --------
    /// >>> import json, tvset
    /// >>> json.loads(tvset.Scenario.paper().to_json())["controller"]
    /// {'gamma': 0.2, 'c0': 0.2}
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// The scenario as TOML.
    ///
    /// Returns
    /// -------
    /// str
    ///
    /// Raises
    /// ------
    /// ScenarioError
    ///     If a value cannot be represented in TOML.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> print(tvset.Scenario.paper().to_toml().splitlines()[0])
    /// name = "paper"
    fn to_toml(&self) -> PyResult<String> {
        core(self.inner.to_toml())
    }

    /// The scenario as plain Python data (``json.loads`` of :meth:`to_json`).
    ///
    /// Returns
    /// -------
    /// dict
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> sorted(tvset.Scenario.paper().to_dict())
    /// ['avoidance', 'controller', 'followers', 'leader', 'name', 'obstacles', 'simulation']
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let json = py.import(intern!(py, "json"))?;
        json.call_method1(intern!(py, "loads"), (self.inner.to_json(),))
    }

    /// Validates the scenario again (every constructor already has).
    ///
    /// Returns
    /// -------
    /// None
    ///
    /// Raises
    /// ------
    /// ScenarioError
    ///     Naming the field's path, for overlapping obstacles, or for a vehicle starting
    ///     inside an avoidance ellipse.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> tvset.Scenario.paper().validate()
    fn validate(&self) -> PyResult<()> {
        core(self.inner.validate())
    }

    /// The scenario's name, or ``None``.
    #[getter]
    fn name(&self) -> Option<String> {
        self.inner.name.clone()
    }

    /// The number of followers ``q``.
    #[getter]
    fn n_followers(&self) -> usize {
        self.inner.followers.len()
    }

    /// The number of obstacles ``m``.
    #[getter]
    fn n_obstacles(&self) -> usize {
        self.inner.obstacles.len()
    }

    /// The obstacles as dicts with keys ``center``, ``a``, ``b``, ``phi``, ``omega``,
    /// ``speed`` and ``direction`` (``None`` where the file leaves them out; see the scenario
    /// schema: ``omega`` signed, or a magnitude with ``direction`` ``"ccw"``, ``"cw"`` or
    /// ``"auto"``, or a mean ``speed`` along the cycle). A new list each time: editing it
    /// changes nothing (a changed scenario is built with ``to_dict`` and ``from_dict``).
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for o in &self.inner.obstacles {
            let d = PyDict::new(py);
            d.set_item(intern!(py, "center"), o.center.to_vec())?;
            d.set_item(intern!(py, "a"), o.a)?;
            d.set_item(intern!(py, "b"), o.b)?;
            d.set_item(intern!(py, "phi"), o.phi)?;
            d.set_item(intern!(py, "omega"), o.omega)?;
            d.set_item(intern!(py, "speed"), o.speed)?;
            d.set_item(intern!(py, "direction"), o.direction.map(|r| r.as_str()))?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The avoidance ellipses (``l = 0``, eq 14) as :class:`Ellipse` objects.
    #[getter]
    fn ellipses(&self) -> PyResult<Vec<Ellipse>> {
        let model = core(self.inner.model())?;
        Ok(model.obstacles.obstacles().iter().map(|o| Ellipse { inner: *o.ellipse() }).collect())
    }

    /// The obstacles' limit cycles (eqs 16/20) as :class:`LimitCycle` objects. For an obstacle
    /// with ``"direction": "auto"`` the sign of its cycle's ``omega`` is not a choice of the
    /// scenario: the cycle returned turns counter-clockwise (``omega > 0``), and the supervisor
    /// picks the side per vehicle and encounter (``SimResult.events`` and ``modes`` say which
    /// obstacle; the recorded trajectory shows the side).
    #[getter]
    fn limit_cycles(&self) -> PyResult<Vec<LimitCycle>> {
        let model = core(self.inner.model())?;
        Ok(model.obstacles.obstacles().iter().map(|o| LimitCycle { inner: *o.cycle() }).collect())
    }

    /// The formation offsets ``(l_x, l_y)`` from the leader (eq 28), shape ``(q, 2)``, read-only
    /// (a scenario does not change: build a changed one with ``to_dict`` and ``from_dict``).
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.followers.len();
        readonly_f64_array(py, &[q, 2], self.inner.followers.iter().flat_map(|f| f.offset).collect())
    }

    /// The followers' initial states ``[x, y, ẋ, ẏ]``, shape ``(q, 4)``, read-only (as
    /// ``offsets``).
    #[getter]
    fn initial_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.followers.len();
        readonly_f64_array(py, &[q, 4], self.inner.followers.iter().flat_map(|f| f.initial_state).collect())
    }

    /// The supervisor's policy, ``"guarded"`` or ``"paper"``.
    #[getter]
    fn policy(&self) -> &'static str {
        self.inner.avoidance.policy.as_str()
    }

    /// The safety level ``k``: a vehicle detects an obstacle inside ``l < k``.
    #[getter]
    fn safety_level(&self) -> f64 {
        self.inner.avoidance.safety_level
    }

    /// The controller's gains as a dict with keys ``gamma`` and ``c0`` (a new dict each time, as
    /// ``obstacles``).
    #[getter]
    fn controller<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item(intern!(py, "gamma"), self.inner.controller.gamma)?;
        d.set_item(intern!(py, "c0"), self.inner.controller.c0)?;
        Ok(d)
    }

    /// The default run options as a dict with keys ``t_end``, ``dt``, ``record_every`` (a new
    /// dict each time, as ``obstacles``).
    #[getter]
    fn simulation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.simulation;
        let d = PyDict::new(py);
        d.set_item(intern!(py, "t_end"), s.t_end)?;
        d.set_item(intern!(py, "dt"), s.dt)?;
        d.set_item(intern!(py, "record_every"), s.record_every)?;
        Ok(d)
    }

    /// The leader's *nominal* path (no obstacle avoidance) at times ``t``.
    ///
    /// Parameters
    /// ----------
    /// t : float or array_like, shape (N,)
    ///     Times.
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N, 6) or (6,)
    ///     Columns ``x, y, ẋ, ẏ, ẍ, ÿ``, as in :attr:`SimResult.leader`.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> s = tvset.Scenario.paper()
    /// >>> s.leader_path([0.0, 1.0]).shape
    /// (2, 6)
    /// >>> s.leader_path(0.0)[:4].tolist()
    /// [0.0, 0.0, 1.0, 0.6]
    fn leader_path<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (times, scalar) = scalar_or_vector(t, "t")?;
        check_alloc(py, "t", &[times.len()], 6 * times.len() as u128)?;
        let model = core(self.inner.model())?;
        let rows: Vec<[f64; 6]> = py.detach(|| {
            times
                .iter()
                .map(|&ti| {
                    let k = model.path.sample(ti);
                    [k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y]
                })
                .collect()
        });
        check_results("t", &times, &rows, "the leader's path")?;
        let out: Vec<f64> = rows.into_iter().flatten().collect();
        let shape: &[usize] = if scalar { &[6] } else { &[times.len(), 6] };
        f64_array(py, shape, out)
    }

    fn __repr__(&self) -> String {
        let name = match &self.inner.name {
            Some(n) => format!("{n:?}").replace('"', "'"),
            None => "None".to_owned(),
        };
        format!(
            "Scenario(name={name}, followers={}, obstacles={}, policy='{}')",
            self.inner.followers.len(),
            self.inner.obstacles.len(),
            self.inner.avoidance.policy.as_str()
        )
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let ctor = slf.get_type().getattr(intern!(py, "from_json"))?;
        let args = PyTuple::new(py, [PyString::new(py, &slf.get().inner.to_json())])?;
        Ok((ctor, args))
    }
}

fn invalid(name: &str, value: impl std::fmt::Display, expected: &str) -> PyErr {
    PyTvsetError(Error::invalid(name, value, expected)).into()
}

/// An optional name argument (`None` or absent: `None`): the `str`, or a `TypeError` naming
/// `name` and saying `what` it must be.
pub(crate) fn opt_name(obj: Option<&Bound<'_, PyAny>>, name: &str, what: &str) -> PyResult<Option<String>> {
    match obj {
        Some(p) if !p.is_none() => {
            let text = p.cast::<PyString>().map_err(|_| not_a(p, name, what))?;
            Ok(Some(text.to_cow()?.into_owned()))
        }
        _ => Ok(None),
    }
}

/// The run options shared by [`simulate_arrays`] and [`simulate_many_arrays`], as given
/// (`None`: the scenario's own value).
struct RunArgs {
    t_end: Option<f64>,
    dt: Option<f64>,
    policy: Option<Policy>,
    record_every: Option<usize>,
    parallel: bool,
    pair_levels: PairLevels,
}

impl RunArgs {
    fn extract(
        t_end: Option<&Bound<'_, PyAny>>,
        dt: Option<&Bound<'_, PyAny>>,
        policy: Option<&Bound<'_, PyAny>>,
        record_every: Option<&Bound<'_, PyAny>>,
        parallel: Option<&Bound<'_, PyAny>>,
        pair_levels: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let t_end = opt_real(t_end, "t_end")?;
        let dt = opt_real(dt, "dt")?;
        let policy = opt_name(policy, "policy", "a str (\"guarded\" or \"paper\")")?;
        let policy = policy.map(|p| core(Policy::parse(&p))).transpose()?;
        const STRIDE: &str = "a stride >= 0 (0 records nothing)";
        let record_every = match record_every {
            Some(r) if !r.is_none() => {
                let r = integer(r, "record_every", STRIDE)?;
                Some(usize::try_from(r).map_err(|_| invalid("record_every", r, STRIDE))?)
            }
            _ => None,
        };
        let parallel = parallel.map_or(Ok(false), |p| bool_arg(p, "parallel"))?;
        let pair_levels = opt_name(pair_levels, "pair_levels", "a str (\"auto\", \"all\" or \"per_vehicle\")")?;
        let pair_levels = pair_levels.map_or(Ok(PairLevels::Auto), |p| core(PairLevels::parse(&p)))?;
        Ok(RunArgs { t_end, dt, policy, record_every, parallel, pair_levels })
    }

    /// The options for one scenario (its own values where none were given).
    fn options(&self, sc: &CoreScenario) -> SimOptions {
        let defaults = sc.simulation;
        SimOptions {
            t_end: self.t_end.unwrap_or(defaults.t_end),
            dt: self.dt.unwrap_or(defaults.dt),
            record_every: self.record_every.unwrap_or(defaults.record_every),
            parallel: self.parallel,
            policy: self.policy,
            pair_levels: self.pair_levels,
        }
    }
}

/// The bytes the recorded arrays of a run of `q` followers will take, or `None` when the
/// options are invalid (the core reports those, naming the parameter).
fn record_bytes(options: &SimOptions, q: usize) -> Option<u128> {
    let n_records = u128::from(options.steps_and_records()?.1);
    // t, leader (6), formation error: 8 f64; states (4q), controls (2q): 6q f64;
    // modes (u8) and mode obstacles (i32) per vehicle: 5 (q + 1) bytes.
    let q = q as u128;
    Some(n_records.saturating_mul(8 * 8 + 6 * 8 * q + 5 * (q + 1)))
}

/// An `InvalidParameterError` before the run if its recorded arrays would not fit in memory
/// (`t_end = 1e9` at `dt = 1e-3`, say), rather than an aborted process.
fn check_record_memory(py: Python<'_>, options: &SimOptions, q: usize, what: &str) -> PyResult<()> {
    let Some(bytes) = record_bytes(options, q) else { return Ok(()) };
    check_bytes(
        py,
        "t_end, dt, record_every",
        &format!("({:?}, {:?}, {}){what}", options.t_end, options.dt, options.record_every),
        bytes,
        "; record fewer samples (a larger record_every, or 0) or a shorter run",
    )
}

/// The leader's look-ahead ring holds `max(lookahead, transition_out) / dt` steps of about
/// 250 bytes each, allocated before the first step: a tiny `dt` (1e-9) would ask
/// for terabytes and abort the process, or (1e-300) loop for ever. Refused here, naming `dt`.
pub(crate) fn check_horizon_memory(py: Python<'_>, sc: &CoreScenario, dt: f64) -> PyResult<()> {
    const BYTES_PER_STEP: f64 = 256.0;
    let a = &sc.avoidance;
    let longest = a.lookahead.max(a.transition_out).max(a.transition_in);
    if !(dt.is_finite() && dt > 0.0 && longest.is_finite()) {
        return Ok(()); // the core names these
    }
    let bytes = (longest / dt).round() * BYTES_PER_STEP;
    let bytes = if bytes < 1e30 { bytes as u128 } else { u128::MAX };
    check_bytes(
        py,
        "dt",
        &format!("{dt:?} (the supervisor looks {longest:?} s ahead)"),
        bytes,
        "; the leader's look-ahead keeps one entry per step: use a larger dt",
    )
}

pub(crate) fn scenario_arg<'a, 'py>(obj: &'a Bound<'py, PyAny>, name: &str) -> PyResult<&'a Bound<'py, Scenario>> {
    obj.cast::<Scenario>()
        .map_err(|_| PyTypeError::new_err(format!("{name} must be a tvset.Scenario, got {}", type_name(obj))))
}

/// The number of times a run of ``scenario`` records (``len(result.t)``) with these options
/// (the scenario's own where ``None``), or ``None`` for options the run refuses. For
/// :func:`tvset.simulate_many`'s check of a stacked batch before it runs.
#[pyfunction]
#[pyo3(signature = (scenario, t_end = None, dt = None, record_every = None))]
pub fn record_count(
    scenario: &Bound<'_, PyAny>,
    t_end: Option<&Bound<'_, PyAny>>,
    dt: Option<&Bound<'_, PyAny>>,
    record_every: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<u64>> {
    let scenario = scenario_arg(scenario, "scenario")?;
    let args = RunArgs::extract(t_end, dt, None, record_every, None, None)?;
    Ok(args.options(&scenario.get().inner).steps_and_records().map(|(_, records)| records))
}

/// Runs a scenario and returns the raw result as a dict of numpy arrays; use
/// :func:`tvset.simulate`, which wraps it into a :class:`tvset.SimResult`.
///
/// ``None`` arguments take the scenario's own ``simulation`` values and avoidance policy.
/// The whole run happens with the GIL released.
#[pyfunction]
#[pyo3(
    signature = (scenario, t_end = None, dt = None, policy = None, record_every = None, parallel = None, pair_levels = None),
    text_signature = "(scenario, t_end=None, dt=None, policy=None, record_every=None, parallel=False, pair_levels=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn simulate_arrays<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    t_end: Option<&Bound<'py, PyAny>>,
    dt: Option<&Bound<'py, PyAny>>,
    policy: Option<&Bound<'py, PyAny>>,
    record_every: Option<&Bound<'py, PyAny>>,
    parallel: Option<&Bound<'py, PyAny>>,
    pair_levels: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario_arg(scenario, "scenario")?;
    let args = RunArgs::extract(t_end, dt, policy, record_every, parallel, pair_levels)?;
    let sc = &scenario.get().inner;
    let options = args.options(sc);
    check_horizon_memory(py, sc, options.dt)?;
    check_record_memory(py, &options, sc.followers.len(), "")?;
    // The recording goes into buffers freed by earlier results, where the pool has them.
    let buffers = recycle::buffers(sc.followers.len(), options.steps_and_records().map(|(_, r)| r));
    let res = core(py.detach(|| simulate_with_buffers(sc, &options, buffers)))?;
    result_dict(py, res)
}

/// Runs many scenarios on ``threads`` threads (default: one per core), each sequential
/// inside, and returns one entry per scenario, in order: the raw result dict (as
/// :func:`simulate_arrays`) or, for a scenario that failed, its exception object. Use
/// :func:`tvset.simulate_many`.
///
/// With ``stack=True``, one dict instead: the arrays of :func:`simulate_arrays` with a leading
/// scenario axis (every run must have the first one's numbers of followers, obstacles and
/// records), ``final_formation_error`` and ``dt`` arrays, ``policy`` and ``events`` lists,
/// ``q``, ``m``, and ``error``: ``None``, or ``(i, exception)`` for the first scenario ``i``
/// that failed (then the arrays are not there).
///
/// The batch runs with the GIL released on a worker thread while the calling thread wakes every
/// 0.1 s: it calls ``progress(done, total)`` (if given, and ``done`` has grown) and checks for
/// signals. Ctrl-C (``KeyboardInterrupt``), or an exception raised by ``progress``, cancels the
/// batch: the scenarios not yet started are skipped and the exception is raised once the
/// running ones have finished.
#[pyfunction]
#[pyo3(signature = (scenarios, t_end = None, dt = None, policy = None, record_every = None, threads = None, progress = None, pair_levels = None, stack = false))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_many_arrays<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    t_end: Option<&Bound<'py, PyAny>>,
    dt: Option<&Bound<'py, PyAny>>,
    policy: Option<&Bound<'py, PyAny>>,
    record_every: Option<&Bound<'py, PyAny>>,
    threads: Option<&Bound<'py, PyAny>>,
    progress: Option<&Bound<'py, PyAny>>,
    pair_levels: Option<&Bound<'py, PyAny>>,
    stack: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if scenarios.is_instance_of::<PyString>() || scenarios.cast::<Scenario>().is_ok() {
        return Err(PyTypeError::new_err(format!(
            "scenarios must be a sequence of tvset.Scenario, got {}",
            short_repr(scenarios)
        )));
    }
    let items: Vec<Bound<'py, PyAny>> = scenarios
        .try_iter()
        .map_err(|_| {
            PyTypeError::new_err(format!(
                "scenarios must be a sequence of tvset.Scenario, got {}",
                short_repr(scenarios)
            ))
        })?
        .collect::<PyResult<_>>()?;
    let mut list: Vec<CoreScenario> = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        list.push(scenario_arg(item, &format!("scenarios[{i}]"))?.get().inner.clone());
    }
    let args = RunArgs::extract(t_end, dt, policy, record_every, None, pair_levels)?;
    const THREADS: &str = "a number of threads >= 1 (None: one per core)";
    let threads = match threads {
        Some(t) if !t.is_none() => {
            let n = integer(t, "threads", THREADS)?;
            Some(usize::try_from(n).ok().filter(|&n| n >= 1).ok_or_else(|| invalid("threads", n, THREADS))?)
        }
        _ => None,
    };
    let progress: Option<Py<PyAny>> = match progress {
        Some(p) if !p.is_none() => {
            if !p.is_callable() {
                return Err(not_a(p, "progress", "a callable progress(done, total) or None"));
            }
            Some(p.clone().unbind())
        }
        _ => None,
    };
    // Scenarios sharing their options run as one batch; the memory of every result counts.
    let options: Vec<SimOptions> = list.iter().map(|s| args.options(s)).collect();
    for (i, (s, o)) in list.iter().zip(&options).enumerate() {
        check_horizon_memory(py, s, o.dt)
            .map_err(|e| PyErr::from_type(e.get_type(py), format!("scenarios[{i}]: {}", e.value(py))))?;
    }
    let total: u128 = list.iter().zip(&options).filter_map(|(s, o)| record_bytes(o, s.followers.len())).sum();
    if let Some(opts) = options.first() {
        check_bytes(
            py,
            "t_end, dt, record_every",
            &format!("({:?}, {:?}, {}) for {} scenarios", opts.t_end, opts.dt, opts.record_every, list.len()),
            total,
            "; record fewer samples (a larger record_every, or 0), a shorter run or fewer scenarios at once",
        )?;
    }
    // Scenarios sharing their options (compared bit for bit: a NaN option, an error for every
    // scenario, groups with itself) run as one batch.
    let same = |a: &SimOptions, b: &SimOptions| {
        (a.t_end.to_bits(), a.dt.to_bits(), a.record_every, a.parallel, a.policy)
            == (b.t_end.to_bits(), b.dt.to_bits(), b.record_every, b.parallel, b.policy)
    };
    let mut grouped = vec![false; list.len()];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for i in 0..list.len() {
        if !grouped[i] {
            let group: Vec<usize> =
                (i..list.len()).filter(|&j| !grouped[j] && same(&options[j], &options[i])).collect();
            group.iter().for_each(|&j| grouped[j] = true);
            groups.push(group);
        }
    }
    let total = list.len();
    // Stacked: every scenario of the first one's shape, checked before any run (and before the
    // stack is allocated, at the first one's size: the memory check above counted each
    // scenario's own).
    let q0 = list.first().map_or(0, |s| s.followers.len());
    let n0 = options.first().and_then(|o| o.steps_and_records()).and_then(|(_, n)| usize::try_from(n).ok());
    if stack {
        check_stackable(&list, &options)?;
    }
    let mut stacked = match stack {
        true => Some(py.detach(|| Stack::new(total, q0, n0.unwrap_or(0))).ok_or_else(|| {
            let o = options.first().copied().unwrap_or_default();
            invalid(
                "t_end, dt, record_every",
                format!("({:?}, {:?}, {}) for {total} scenarios", o.t_end, o.dt, o.record_every),
                "stacked arrays whose lengths fit in memory",
            )
        })?),
        false => None,
    };
    let done = AtomicUsize::new(0);
    let cancel = AtomicBool::new(false);
    let stacker = stacked.as_mut().map(|s| s.stacker(total));
    let run = || {
        let mut results: Vec<Option<tvset_core::Result<SimResult>>> = (0..total).map(|_| None).collect();
        let tick = |_: usize, _: usize| {
            done.fetch_add(1, Ordering::SeqCst);
        };
        for group in &groups {
            let batch: Vec<CoreScenario> = group.iter().map(|&j| list[j].clone()).collect();
            let opts = options[group[0]];
            let hooks = BatchHooks { progress: Some(&tick), cancel: Some(&cancel) };
            let records = opts.steps_and_records().map(|(_, n)| n);
            // Stacked, a run records into the buffers of one whose rows were copied; listed,
            // into the pool's, and its arrays go back to the pool when numpy frees them.
            let buffers = |i: usize| match &stacker {
                Some(st) => st.buffers(),
                None => recycle::buffers(batch[i].followers.len(), records),
            };
            let finish = |i: usize, r: tvset_core::Result<SimResult>| match &stacker {
                Some(st) => st.finish(group[i], r),
                None => r,
            };
            for (&j, r) in group.iter().zip(simulate_many_into(&batch, &opts, threads, hooks, &buffers, &finish)) {
                results[j] = r;
            }
        }
        results
    };
    let (results, failure, reported) = py.detach(|| run_polled(run, &done, &cancel, total, progress.as_ref()));
    drop(stacker);
    let outcome = match (failure, results) {
        (None, Ok(results)) => Ok(results),
        (Some(e), _) | (None, Err(e)) => Err(e),
    };
    let results = match outcome {
        Ok(results) => results,
        Err(e) => {
            // Cancelled or failed: the stack's memory goes to the pool, not to waste.
            if let Some(st) = stacked {
                py.detach(|| recycle::give_buffers(st.data));
            }
            return Err(e);
        }
    };
    if let Some(cb) = &progress {
        // The last report: `done` ends at `total` (reported once, also for a batch shorter
        // than one poll).
        let now = done.load(Ordering::SeqCst);
        if now != reported {
            cb.call1(py, (now, total))?;
        }
    }
    if let Some(stacked) = stacked {
        return stacked_dict(py, stacked, results).map(Bound::into_any);
    }
    let out = PyList::empty(py);
    for r in results {
        match r {
            Some(Ok(res)) => out.append(result_dict(py, res)?)?,
            Some(Err(e)) => out.append(PyErr::from(PyTvsetError(e)).into_value(py))?,
            None => out.append(py.None())?,
        }
    }
    Ok(out.into_any())
}

/// Whether a batch can be stacked: every scenario with the first one's numbers of followers,
/// obstacles and records (where its options give a number: a run with invalid options fails
/// with its own error), else an `InvalidParameterError` naming the first that differs, as
/// :func:`tvset.simulate_many` words it.
fn check_stackable(list: &[CoreScenario], options: &[SimOptions]) -> PyResult<()> {
    let (Some(first), Some(o0)) = (list.first(), options.first()) else { return Ok(()) };
    let records = |o: &SimOptions| o.steps_and_records().map(|(_, n)| n);
    for (i, (s, o)) in list.iter().zip(options).enumerate().skip(1) {
        let shapes = [
            ("q", Some(s.followers.len() as u64), Some(first.followers.len() as u64), "followers"),
            ("m", Some(s.obstacles.len() as u64), Some(first.obstacles.len() as u64), "obstacles"),
            ("t", records(o), records(o0), "recorded times (set by t_end, dt and record_every)"),
        ];
        for (field, got, want, what) in shapes {
            if let (Some(got), Some(want)) = (got, want) {
                if got != want {
                    let shown = if field == "t" { format!("{got} records") } else { got.to_string() };
                    return Err(invalid(
                        &format!("scenarios[{i}].{field}"),
                        shown,
                        &format!(
                            "the same number of {what} as scenarios[0] ({want}) to stack the results; use the list \
                             form (stack=False) for runs of different shapes"
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The dict of `simulate_many_arrays(..., stack=True)` from the batch's stacked recording and
/// its results (their recordings moved into the stack): the first failure as `error`, else
/// the stacked arrays.
fn stacked_dict<'py>(
    py: Python<'py>,
    stacked: Stack,
    results: Vec<Option<tvset_core::Result<SimResult>>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (q, n) = (stacked.q, stacked.n_records);
    let d = PyDict::new(py);
    let mut runs = Vec::with_capacity(results.len());
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Some(Ok(r)) => runs.push(r),
            Some(Err(e)) => {
                py.detach(|| recycle::give_buffers(stacked.data));
                let err = PyErr::from(PyTvsetError(e)).into_value(py);
                d.set_item("error", (i, err))?;
                return Ok(d);
            }
            None => {
                return Err(PyRuntimeError::new_err(format!(
                    "simulate_many: scenario {i} did not run (a bug in tvset)"
                )))
            }
        }
    }
    let s = runs.len();
    let m = runs.first().map_or(0, |r| r.m);
    let cols = runs.first().map_or(0, |r| r.metrics.min_level_columns);
    if let Some((j, r)) = runs.iter().enumerate().find(|(_, r)| r.m != m || r.metrics.min_level_columns != cols) {
        // (`check_stackable` refused those before the batch.)
        return Err(PyRuntimeError::new_err(format!(
            "simulate_many: run {j} has {} obstacles and {} min_level columns, run 0 {m} and {cols} (a bug in tvset)",
            r.m, r.metrics.min_level_columns
        )));
    }
    let data = stacked.data;
    d.set_item("error", py.None())?;
    d.set_item("q", q)?;
    d.set_item("m", m)?;
    d.set_item("t", recycle::array(py, &[s, n], data.t)?)?;
    d.set_item("states", recycle::array(py, &[s, n, q, 4], data.states)?)?;
    d.set_item("leader", recycle::array(py, &[s, n, 6], data.leader)?)?;
    d.set_item("controls", recycle::array(py, &[s, n, q, 2], data.controls)?)?;
    d.set_item("modes", recycle::array(py, &[s, n, q + 1], data.modes)?)?;
    d.set_item("mode_obstacles", recycle::array(py, &[s, n, q + 1], data.mode_obstacles)?)?;
    d.set_item("formation_error", recycle::array(py, &[s, n], data.formation_error)?)?;
    let gather =
        |f: &dyn Fn(&SimResult) -> &[f64]| runs.iter().flat_map(|r| f(r).iter().copied()).collect::<Vec<f64>>();
    d.set_item("min_level", f64_array(py, &[s, q + 1, cols], gather(&|r| &r.metrics.min_level))?)?;
    d.set_item("peak_control", f64_array(py, &[s, q], gather(&|r| &r.metrics.peak_control))?)?;
    d.set_item("control_energy", f64_array(py, &[s, q], gather(&|r| &r.metrics.control_energy))?)?;
    let switches: Vec<u32> = runs.iter().flat_map(|r| r.metrics.switches.iter().copied()).collect();
    d.set_item("switches", typed_array(py, &[s, q + 1], switches)?)?;
    let blocked: Vec<bool> = runs.iter().flat_map(|r| r.metrics.blocked.iter().copied()).collect();
    d.set_item("blocked", bool_array(py, &[s, q + 1], blocked)?)?;
    let finals: Vec<f64> = runs.iter().map(|r| r.metrics.final_formation_error).collect();
    d.set_item("final_formation_error", f64_array(py, &[s], finals)?)?;
    d.set_item("dt", f64_array(py, &[s], runs.iter().map(|r| r.dt).collect())?)?;
    let policies = PyList::empty(py);
    let events = PyList::empty(py);
    for r in &runs {
        policies.append(r.policy.as_str())?;
        events.append(event_dicts(py, &r.events)?)?;
    }
    d.set_item("policy", policies)?;
    d.set_item("events", events)?;
    Ok(d)
}

/// How often [`run_polled`] reports progress and checks for signals.
const POLL: Duration = Duration::from_millis(100);

/// Runs `work` on a new thread while the calling thread (which must not hold the GIL) wakes
/// every [`POLL`] until it finishes: it takes the GIL for a moment to call `progress(done,
/// total)` when `done` has grown, and to check for signals (Ctrl-C). The first exception (a
/// `KeyboardInterrupt`, or one raised by `progress`) sets `cancel` and is returned alongside
/// `work`'s result, which comes once `work` has wound down, with the last `done` reported. A panic in `work` (a bug) is an
/// error, not a panic crossing into Python.
fn run_polled<T: Send>(
    work: impl FnOnce() -> T + Send,
    done: &AtomicUsize,
    cancel: &AtomicBool,
    total: usize,
    progress: Option<&Py<PyAny>>,
) -> (PyResult<T>, Option<PyErr>, usize) {
    let (finished, wait) = mpsc::channel::<()>();
    std::thread::scope(|scope| {
        let worker = scope.spawn(move || {
            let out = work();
            // Dropping the sender (also on a panic) wakes the poller at once.
            drop(finished);
            out
        });
        let mut reported = 0;
        let mut failure: Option<PyErr> = None;
        while let Err(RecvTimeoutError::Timeout) = wait.recv_timeout(POLL) {
            if failure.is_some() {
                continue;
            }
            let outcome = Python::attach(|py| -> PyResult<()> {
                let now = done.load(Ordering::SeqCst);
                if let Some(cb) = progress {
                    if now != reported {
                        reported = now;
                        cb.call1(py, (now, total))?;
                    }
                }
                py.check_signals()
            });
            if let Err(e) = outcome {
                cancel.store(true, Ordering::SeqCst);
                failure = Some(e);
            }
        }
        let out = worker
            .join()
            .map_err(|_| PyRuntimeError::new_err("simulate_many: a worker thread panicked (a bug in tvset)"));
        (out, failure, reported)
    })
}

/// Events as a list of dicts with keys ``t``, ``vehicle`` (``"leader"`` or the follower's
/// index), ``kind`` and ``obstacle`` (`SimResult.events`, `Onboard.events`).
pub(crate) fn event_dicts<'py>(py: Python<'py>, list: &[Event]) -> PyResult<Bound<'py, PyList>> {
    let events = PyList::empty(py);
    for e in list {
        let ev = PyDict::new(py);
        ev.set_item(intern!(py, "t"), e.t)?;
        match e.vehicle {
            VehicleId::Leader => ev.set_item(intern!(py, "vehicle"), intern!(py, "leader"))?,
            VehicleId::Follower(i) => ev.set_item(intern!(py, "vehicle"), i)?,
        }
        ev.set_item(intern!(py, "kind"), e.kind.as_str())?;
        ev.set_item(intern!(py, "obstacle"), e.obstacle)?;
        events.append(ev)?;
    }
    Ok(events)
}

fn result_dict(py: Python<'_>, r: SimResult) -> PyResult<Bound<'_, PyDict>> {
    let (n, q, m) = (r.t.len(), r.q, r.m);
    let d = PyDict::new(py);
    let events = event_dicts(py, &r.events)?;
    d.set_item(intern!(py, "q"), q)?;
    d.set_item(intern!(py, "m"), m)?;
    d.set_item(intern!(py, "dt"), r.dt)?;
    d.set_item(intern!(py, "policy"), r.policy.as_str())?;
    // The recording's buffers go back to the pool when numpy frees them (`recycle`).
    d.set_item(intern!(py, "t"), recycle::array(py, &[n], r.t)?)?;
    d.set_item(intern!(py, "states"), recycle::array(py, &[n, q, 4], r.states)?)?;
    d.set_item(intern!(py, "leader"), recycle::array(py, &[n, 6], r.leader)?)?;
    d.set_item(intern!(py, "controls"), recycle::array(py, &[n, q, 2], r.controls)?)?;
    d.set_item(intern!(py, "modes"), recycle::array(py, &[n, q + 1], r.modes)?)?;
    d.set_item(intern!(py, "mode_obstacles"), recycle::array(py, &[n, q + 1], r.mode_obstacles)?)?;
    d.set_item(intern!(py, "formation_error"), recycle::array(py, &[n], r.formation_error)?)?;
    d.set_item(intern!(py, "events"), events)?;
    let mt = r.metrics;
    d.set_item(intern!(py, "min_level"), f64_array(py, &[q + 1, mt.min_level_columns], mt.min_level)?)?;
    d.set_item(intern!(py, "peak_control"), f64_array(py, &[q], mt.peak_control)?)?;
    d.set_item(intern!(py, "control_energy"), f64_array(py, &[q], mt.control_energy)?)?;
    d.set_item(intern!(py, "switches"), typed_array(py, &[q + 1], mt.switches)?)?;
    d.set_item(intern!(py, "blocked"), bool_array(py, &[q + 1], mt.blocked)?)?;
    d.set_item(intern!(py, "final_formation_error"), mt.final_formation_error)?;
    Ok(d)
}

/// Registers the scenario class, the simulator and the name tables.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scenario>()?;
    m.add_function(wrap_pyfunction!(simulate_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(record_count, m)?)?;
    // (In the order of the modes' `u8` codes, `SimResult.modes`; the kinds in the order a
    // vehicle meets them.)
    m.add("MODE_NAMES", PyTuple::new(m.py(), ModeKind::ALL.map(|k| k.as_str()))?)?;
    m.add("EVENT_KINDS", PyTuple::new(m.py(), EventKind::ALL.map(|k| k.as_str()))?)?;
    Ok(())
}

/// The path (`followers[0].initial_state[3]`, as the scenario errors spell it) and value of the
/// first non-finite float, or integer beyond the float64 range, in `obj`'s dicts, lists and
/// tuples (numpy arrays and scalars through their `tolist`), in the order `json.dumps` writes
/// them.
fn first_non_finite(obj: &Bound<'_, PyAny>, path: String) -> PyResult<Option<(String, NonFinite)>> {
    if let Ok(f) = obj.cast::<pyo3::types::PyFloat>() {
        let v = f.value();
        return Ok((!v.is_finite()).then_some((path, NonFinite::Float(v))));
    }
    if obj.is_instance_of::<pyo3::types::PyInt>() && !obj.is_instance_of::<pyo3::types::PyBool>() {
        // (JSON would hold its digits, and the parser then calls the number out of range at a
        // line and column of the internal text.)
        if obj.extract::<f64>().is_err() {
            // (Its bits, not its digits: `str` of an integer of more than 4300 digits raises.)
            let bits: u64 = obj.call_method0(intern!(obj.py(), "bit_length"))?.extract()?;
            return Ok(Some((path, NonFinite::Int(bits))));
        }
        return Ok(None);
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        for (k, v) in d.iter() {
            let key = k.str()?.to_string();
            let p = if path.is_empty() { key } else { format!("{path}.{key}") };
            if let Some(found) = first_non_finite(&v, p)? {
                return Ok(Some(found));
            }
        }
        return Ok(None);
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        for (i, v) in obj.try_iter()?.enumerate() {
            if let Some(found) = first_non_finite(&v?, format!("{path}[{i}]"))? {
                return Ok(Some(found));
            }
        }
        return Ok(None);
    }
    if !obj.is_instance_of::<PyString>() && obj.hasattr(intern!(obj.py(), "tolist"))? {
        return first_non_finite(&obj.call_method0(intern!(obj.py(), "tolist"))?, path);
    }
    Ok(None)
}

/// What [`first_non_finite`] found: a NaN or infinite float, or an integer (its number of
/// bits) beyond the float64 range.
enum NonFinite {
    Float(f64),
    Int(u64),
}
