//! `tvset.Onboard`: the supervised formation controller fed measured states
//! (`tvset_core::onboard`).

use nalgebra::{Vector2, Vector4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyList;
use tvset_core::onboard::{Hold, Onboard as CoreOnboard, OnboardOptions};
use tvset_core::supervisor::Policy;
use tvset_core::Error;

use crate::arrays::{bool_array, f64_array, fmt_shape, opt_real, typed_array, F64View};
use crate::errors::{core, PyTvsetError};
use crate::sim::{check_horizon_memory, event_dicts, opt_name, scenario_arg};

/// The supervised formation controller for real vehicles: the simulator's switching rules
/// and eq 11's control, fed measured states instead of integrating a model.
///
/// Call :meth:`control` once per control period ``dt`` (the ``n``-th call is at
/// ``t = n·dt``) with every follower's measured state; it runs what :func:`tvset.simulate`
/// runs at that step before integrating -- the virtual leader's reference planned ahead with
/// its own avoidance, each follower's supervisor (detection, transitions, the limit cycles of
/// eqs 36-38), its reference and the control of eq 11 -- and returns the controls to hold
/// until the next call.
///
/// Parameters
/// ----------
/// scenario : Scenario
///     The leader's path, the followers' offsets, the controller, the obstacles and the
///     supervisor's settings (its followers' initial states are not used).
/// dt : float, optional
///     The control period; default the scenario's ``simulation.dt``. The guarded policy's
///     guarantees are tested for 0.005 to 0.02.
/// policy : {"guarded", "paper"}, optional
///     Override the scenario's policy.
/// hold : {"mean", "sample"}, default "mean"
///     What :meth:`control` returns. ``"mean"``: the mean over the period of eq 11's control
///     along the model's RK4 prediction from the measured state, ``(u1 + 2 u2 + 2 u3 + u4)/6``;
///     held constant it gives a double integrator the simulator's velocity change, and its
///     position to O(dt³), so the vehicle tracks its reference as a simulated one does (on the
///     paper preset under an exact zero-order hold no follower crosses an ellipse by more than
///     2e-6 in level at ``dt = 0.02``, measured; the tests check 50·dt³). ``"sample"``: eq 11
///     at the measured state (``u1``, the control :func:`tvset.simulate` records); held, it lags a short transition's quintic (on
///     the same preset at ``dt = 0.02`` a follower dips to level -0.013, inside its ellipse).
///
/// Raises
/// ------
/// InvalidParameterError
///     For a bad ``dt``, ``policy`` or ``hold`` (naming it).
/// ScenarioError
///     When the leader's reference starts inside an avoidance ellipse.
/// SimulationError
///     When the leader's reference leaves the simulator's range (beyond 1e100) within the
///     look-ahead (``avoidance.lookahead``, planned at construction), naming the time.
///
/// Examples
/// --------
/// >>> import numpy as np
/// >>> import tvset
/// >>> s = tvset.Scenario.paper()
/// >>> ctrl = tvset.Onboard(s, dt=0.01)
/// >>> x = s.initial_states.copy()            # (q, 4): the vehicles' measured states
/// >>> for _ in range(2000):                   # 20 s; a double integrator under a zero-order hold
/// ...     u = ctrl.control(x)                 # (q, 2)
/// ...     x[:, :2] += x[:, 2:] * 0.01 + 0.5 * u * 0.01**2
/// ...     x[:, 2:] += u * 0.01
/// >>> ctrl.t, ctrl.ticks
/// (20.0, 2000)
/// >>> bool(np.all(np.abs(x[:, :2] - ctrl.targets[:, :2]) < 0.05))   # formation held
/// True
#[pyclass(module = "tvset", name = "Onboard")]
#[derive(Debug, Clone)]
pub struct Onboard {
    inner: CoreOnboard,
    /// The core call's arguments, kept from call to call.
    states: Vec<Vector4<f64>>,
    accelerations: Vec<Vector2<f64>>,
    out: Vec<Vector2<f64>>,
}

/// Reads `obj` as `q` rows of `K` finite values into `dst` (a C-contiguous float64 array is
/// read in place); a `ValueError` naming `name` for another shape, an
/// `InvalidParameterError` naming the entry (`states[1, 2]`) for a non-finite value.
fn read_rows<const K: usize>(
    obj: &Bound<'_, PyAny>,
    name: &'static str,
    q: usize,
    mut dst: impl FnMut(usize, &[f64]),
) -> PyResult<()> {
    let view = F64View::extract(obj, name)?;
    if view.shape != [q, K] {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape ({q}, {K}) (one row per follower), got {}",
            fmt_shape(&view.shape)
        )));
    }
    let data = view.as_slice()?;
    if let Some(flat) = data.iter().position(|v| v.is_nan() || v.abs() > tvset_core::sim::DIVERGENCE_LIMIT) {
        let (name, value) = (format!("{name}[{}, {}]", flat / K, flat % K), data[flat]);
        let e = if value.is_finite() {
            Error::invalid(name, value, "a magnitude of at most 1e100")
        } else {
            Error::NonFinite { name, value }
        };
        return Err(PyTvsetError(e).into());
    }
    for (i, row) in data.chunks_exact(K).enumerate() {
        dst(i, row);
    }
    Ok(())
}

#[pymethods]
impl Onboard {
    #[new]
    #[pyo3(signature = (scenario, dt = None, policy = None, hold = None), text_signature = "(scenario, dt=None, policy=None, hold='mean')")]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        dt: Option<&Bound<'_, PyAny>>,
        policy: Option<&Bound<'_, PyAny>>,
        hold: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let sc = &scenario_arg(scenario, "scenario")?.get().inner;
        let dt = opt_real(dt, "dt")?.unwrap_or(sc.simulation.dt);
        let policy = opt_name(policy, "policy", "a str (\"guarded\" or \"paper\")")?;
        let policy = policy.map(|p| core(Policy::parse(&p))).transpose()?;
        let hold = opt_name(hold, "hold", "a str (\"mean\" or \"sample\")")?;
        let hold = hold.map_or(Ok(Hold::Mean), |h| core(Hold::parse(&h)))?;
        check_horizon_memory(py, sc, dt)?;
        let model = core(sc.model())?;
        let inner = core(py.detach(|| CoreOnboard::new(&model, &OnboardOptions { dt, policy, hold })))?;
        let q = inner.n_followers();
        Ok(Onboard {
            inner,
            states: vec![Vector4::zeros(); q],
            accelerations: vec![Vector2::zeros(); q],
            out: vec![Vector2::zeros(); q],
        })
    }

    /// The controls for the current period, then on to the next.
    ///
    /// Parameters
    /// ----------
    /// states : array_like, shape (q, 4)
    ///     Each follower's measured ``[x, y, ẋ, ẏ]`` at ``t``.
    /// accelerations : array_like, shape (q, 2), optional
    ///     Each follower's measured or estimated acceleration, which the supervisor's
    ///     detection reads. Default: the control returned by the previous call (what a
    ///     zero-order hold applies; at the first call, the control the nominal target asks
    ///     for).
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (q, 2)
    ///     The controls ``[u_x, u_y]`` to apply until the next call.
    ///
    /// Raises
    /// ------
    /// ValueError
    ///     For a wrong shape (naming the argument); ``InvalidParameterError`` for NaN or inf
    ///     (naming the entry, e.g. ``states[1, 2]``) or magnitudes beyond 1e100. These are
    ///     checked before anything changes: the call can be repeated with good data.
    /// ScenarioError
    ///     At the first call, for a follower measured inside an avoidance ellipse.
    /// SimulationError
    ///     When a follower's reference or control leaves the finite range (beyond 1e100: the
    ///     paper policy's cycle entered far outside its ellipse), naming the follower; every
    ///     later call raises it again.
    #[pyo3(signature = (states, accelerations = None))]
    fn control<'py>(
        &mut self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        accelerations: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        // A controller stopped by a divergence says so first, whatever the arguments.
        if let Some(e) = self.inner.error() {
            return Err(PyTvsetError(e.clone()).into());
        }
        let q = self.inner.n_followers();
        let xs = &mut self.states;
        read_rows::<4>(states, "states", q, |i, row| xs[i] = Vector4::from_column_slice(row))?;
        let given = match accelerations {
            Some(a) if !a.is_none() => {
                let acc = &mut self.accelerations;
                read_rows::<2>(a, "accelerations", q, |i, row| acc[i] = Vector2::from_column_slice(row))?;
                true
            }
            _ => false,
        };
        let Onboard { inner, states, accelerations, out } = self;
        let acc = given.then_some(&accelerations[..]);
        core(py.detach(|| inner.control(states, acc, out)))?;
        f64_array(py, &[q, 2], out.iter().flat_map(|u| [u.x, u.y]).collect())
    }

    /// The number of followers ``q``.
    #[getter]
    fn n_followers(&self) -> usize {
        self.inner.n_followers()
    }

    /// The control period.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }

    /// The calls made so far.
    #[getter]
    fn ticks(&self) -> u64 {
        self.inner.ticks()
    }

    /// The time of the next call, ``ticks * dt``.
    #[getter]
    fn t(&self) -> f64 {
        self.inner.t()
    }

    /// The supervisors' policy, ``"guarded"`` or ``"paper"``.
    #[getter]
    fn policy(&self) -> &'static str {
        self.inner.policy().as_str()
    }

    /// What :meth:`control` returns, ``"mean"`` or ``"sample"``.
    #[getter]
    fn hold(&self) -> &'static str {
        self.inner.hold().as_str()
    }

    /// The last call's events (leader first, then the followers in order), as dicts with keys
    /// ``t``, ``vehicle`` (``"leader"`` or the follower's index), ``kind`` and ``obstacle``,
    /// as in ``SimResult.events``.
    #[getter]
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        event_dicts(py, self.inner.events())
    }

    /// The modes after the last call, ``(q + 1,)`` uint8 (leader first), coded as
    /// ``SimResult.modes`` (``tvset.MODE_NAMES``).
    #[getter]
    fn modes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.n_followers();
        let mut m = vec![self.inner.leader_mode() as u8];
        m.extend((0..q).map(|i| self.inner.follower_mode(i) as u8));
        typed_array(py, &[q + 1], m)
    }

    /// The obstacle of each mode after the last call, ``(q + 1,)`` int32, -1 for none.
    #[getter]
    fn mode_obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.n_followers();
        let code = |o: Option<usize>| o.map_or(-1, |j| j as i32);
        let mut m = vec![code(self.inner.leader_obstacle())];
        m.extend((0..q).map(|i| code(self.inner.follower_obstacle(i))));
        typed_array(py, &[q + 1], m)
    }

    /// The virtual leader's reference at the last call, ``(6,)``: x, y, vx, vy, ax, ay.
    #[getter]
    fn leader<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let k = self.inner.leader();
        f64_array(py, &[6], vec![k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y])
    }

    /// The reference each follower tracked at the last call, ``(q, 6)``: x, y, vx, vy, ax, ay
    /// (eq 28's target, a transition's quintic or the limit-cycle solution); zeros before the
    /// first call.
    #[getter]
    fn targets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.n_followers();
        let data = (0..q)
            .flat_map(|i| {
                let k = self.inner.target(i);
                [k.pos.x, k.pos.y, k.vel.x, k.vel.y, k.acc.x, k.acc.y]
            })
            .collect();
        f64_array(py, &[q, 6], data)
    }

    /// The mode switches so far, ``(q + 1,)`` uint32, leader first (as ``modes`` and
    /// ``SimResult.switches``).
    #[getter]
    fn switches<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.n_followers();
        let mut s = vec![self.inner.leader_switches()];
        s.extend((0..q).map(|i| self.inner.follower_switches(i)));
        typed_array(py, &[q + 1], s)
    }

    /// Whether each vehicle has been reported blocked, ``(q + 1,)`` bool, leader first (as
    /// ``modes`` and ``SimResult.blocked``).
    #[getter]
    fn blocked<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let q = self.inner.n_followers();
        let mut b = vec![self.inner.leader_blocked()];
        b.extend((0..q).map(|i| self.inner.follower_blocked(i)));
        bool_array(py, &[q + 1], b)
    }

    fn __repr__(&self) -> String {
        format!(
            "Onboard(followers={}, dt={:?}, policy='{}', hold='{}', t={:?})",
            self.inner.n_followers(),
            self.inner.dt(),
            self.inner.policy().as_str(),
            self.inner.hold().as_str(),
            self.inner.t()
        )
    }
}
