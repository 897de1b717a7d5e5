//! `tvset.Scenario` (scenario files, the paper preset) and the simulator.
//!
//! [`simulate_arrays`] runs `tvset_core::sim::simulate` with the GIL released and hands the
//! result back as a dict of numpy arrays (the buffers are moved into numpy, not copied); the
//! pure-Python `tvset.simulate` wraps that dict into a `tvset.SimResult`.

use std::path::PathBuf;

use pyo3::exceptions::PyTypeError;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};
use tvset_core::path::Path as _;
use tvset_core::scenario::Scenario as CoreScenario;
use tvset_core::sim::{simulate as core_simulate, SimOptions, SimResult};
use tvset_core::supervisor::{EventKind, ModeKind, Policy};
use tvset_core::{Error, VehicleId};

use crate::arrays::{bool_array, f64_array, scalar_or_vector, typed_array};
use crate::errors::{core, PyTvsetError};
use crate::geometry::{Ellipse, LimitCycle};

/// The four modes, in the order of their `u8` codes (`SimResult.modes`).
const MODES: [ModeKind; 4] = [ModeKind::Nominal, ModeKind::TransitionIn, ModeKind::OnCycle, ModeKind::TransitionOut];

/// The event kinds of `SimResult.events`, in the order a vehicle meets them.
const EVENTS: [EventKind; 5] =
    [EventKind::Detected, EventKind::ReachedCycle, EventKind::Leaving, EventKind::Rejoined, EventKind::Blocked];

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
/// ``leader.path.kind`` is ``"sinusoid"`` (``origin``, ``speed``, ``amplitude``,
/// ``frequency``), ``"line"`` (``start``, ``velocity``) or ``"waypoints"`` (``times``,
/// ``points``: a natural cubic spline).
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
/// {'center': [-15.0, 0.0], 'a': 2.0, 'b': 4.0, 'phi': -0.8, 'omega': -0.75}
#[pyclass(frozen, eq, module = "tvset", name = "Scenario")]
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    inner: CoreScenario,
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
    fn from_json(py: Python<'_>, text: String) -> PyResult<Self> {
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
    fn from_toml(py: Python<'_>, text: String) -> PyResult<Self> {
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
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Scenario { inner: core(py.detach(|| CoreScenario::load(&path)))? })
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
        let json = py.import(intern!(py, "json"))?;
        let text: String = json.call_method1(intern!(py, "dumps"), (data,))?.extract()?;
        Self::from_json(py, text)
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
    /// ``"auto"``, or a mean ``speed`` along the cycle).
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

    /// The obstacles' limit cycles (eqs 16/20) as :class:`LimitCycle` objects.
    #[getter]
    fn limit_cycles(&self) -> PyResult<Vec<LimitCycle>> {
        let model = core(self.inner.model())?;
        Ok(model.obstacles.obstacles().iter().map(|o| LimitCycle { inner: *o.cycle() }).collect())
    }

    /// The formation offsets ``(l_x, l_y)`` from the leader (eq 28), shape ``(q, 2)``.
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.followers.len();
        f64_array(py, &[q, 2], self.inner.followers.iter().flat_map(|f| f.offset).collect())
    }

    /// The followers' initial states ``[x, y, ẋ, ẏ]``, shape ``(q, 4)``.
    #[getter]
    fn initial_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.followers.len();
        f64_array(py, &[q, 4], self.inner.followers.iter().flat_map(|f| f.initial_state).collect())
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

    /// The controller's gains as a dict with keys ``gamma`` and ``c0``.
    #[getter]
    fn controller<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item(intern!(py, "gamma"), self.inner.controller.gamma)?;
        d.set_item(intern!(py, "c0"), self.inner.controller.c0)?;
        Ok(d)
    }

    /// The default run options as a dict with keys ``t_end``, ``dt``, ``record_every``.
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
        let model = core(self.inner.model())?;
        let out: Vec<f64> = py.detach(|| {
            times
                .iter()
                .flat_map(|&ti| {
                    let k = model.path.sample(ti);
                    [k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y]
                })
                .collect()
        });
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

/// Runs a scenario and returns the raw result as a dict of numpy arrays; use
/// :func:`tvset.simulate`, which wraps it into a :class:`tvset.SimResult`.
///
/// ``None`` arguments take the scenario's own ``simulation`` values and avoidance policy.
/// The whole run happens with the GIL released.
#[pyfunction]
#[pyo3(signature = (scenario, t_end = None, dt = None, policy = None, record_every = None, parallel = false))]
pub fn simulate_arrays<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    t_end: Option<f64>,
    dt: Option<f64>,
    policy: Option<String>,
    record_every: Option<i64>,
    parallel: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario.cast::<Scenario>().map_err(|_| {
        let ty = scenario.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".to_owned());
        PyTypeError::new_err(format!("scenario must be a tvset.Scenario, got {ty}"))
    })?;
    let sc = &scenario.get().inner;
    let defaults = sc.simulation;
    let policy = policy.map(|p| core(Policy::parse(&p))).transpose()?;
    let record_every = match record_every {
        None => defaults.record_every,
        Some(r) => usize::try_from(r).map_err(|_| invalid("record_every", r, "a stride >= 0 (0 records nothing)"))?,
    };
    let options = SimOptions {
        t_end: t_end.unwrap_or(defaults.t_end),
        dt: dt.unwrap_or(defaults.dt),
        record_every,
        parallel,
        policy,
    };
    let res = core(py.detach(|| core_simulate(sc, &options)))?;
    result_dict(py, res)
}

fn result_dict(py: Python<'_>, r: SimResult) -> PyResult<Bound<'_, PyDict>> {
    let (n, q, m) = (r.t.len(), r.q, r.m);
    let d = PyDict::new(py);
    let events = PyList::empty(py);
    for e in &r.events {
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
    d.set_item("q", q)?;
    d.set_item("m", m)?;
    d.set_item("dt", r.dt)?;
    d.set_item("policy", r.policy.as_str())?;
    d.set_item("t", f64_array(py, &[n], r.t)?)?;
    d.set_item("states", f64_array(py, &[n, q, 4], r.states)?)?;
    d.set_item("leader", f64_array(py, &[n, 6], r.leader)?)?;
    d.set_item("controls", f64_array(py, &[n, q, 2], r.controls)?)?;
    d.set_item("modes", typed_array(py, &[n, q + 1], r.modes)?)?;
    d.set_item("mode_obstacles", typed_array(py, &[n, q + 1], r.mode_obstacles)?)?;
    d.set_item("formation_error", f64_array(py, &[n], r.formation_error)?)?;
    d.set_item("events", events)?;
    let mt = r.metrics;
    d.set_item("min_level", f64_array(py, &[q + 1, m], mt.min_level)?)?;
    d.set_item("peak_control", f64_array(py, &[q], mt.peak_control)?)?;
    d.set_item("control_energy", f64_array(py, &[q], mt.control_energy)?)?;
    d.set_item("switches", typed_array(py, &[q + 1], mt.switches)?)?;
    d.set_item("blocked", bool_array(py, &[q + 1], mt.blocked)?)?;
    d.set_item("final_formation_error", mt.final_formation_error)?;
    Ok(d)
}

/// Registers the scenario class, the simulator and the name tables.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scenario>()?;
    m.add_function(wrap_pyfunction!(simulate_arrays, m)?)?;
    m.add("MODE_NAMES", PyTuple::new(m.py(), MODES.map(|k| k.as_str()))?)?;
    m.add("EVENT_KINDS", PyTuple::new(m.py(), EVENTS.map(|k| k.as_str()))?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::MODES;

    #[test]
    fn mode_names_are_indexed_by_their_codes() {
        for (i, k) in MODES.iter().enumerate() {
            assert_eq!(*k as usize, i);
        }
    }
}
