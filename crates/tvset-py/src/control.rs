//! `tvset.FormationController`: eq 11 for the double integrator (eqs 23–33).

use numpy::{PyArray1, PyArray2, PyArrayDyn, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use tvset_core::control::{BatchRows, FormationController as CoreController};

use crate::arrays::{fmt_shape, opt_real, RowsView};
use crate::errors::core;

/// The distributed formation controller for planar double integrators (eqs 23–33).
///
/// Eq 11 (Theorem 2.2) with ``f = A η``, ``G = B`` (eq 26), the Lyapunov function
/// ``V = eᵀ P e``, ``e = η − p`` (eqs 30–31), the comparison function ``w(V) = −γ V``
/// (eq 33) and ``∂V/∂t = −V′ ṗ``::
///
///     σ = Gᵀ V′ᵀ,   μ = V′ (A η − ṗ) + γ V + σᵀ u_e,   λ = μ² + |σ|⁴
///     u = u_e − (c0 + (μ + √λ)/|σ|²) σ     (σ ≠ 0),      u = u_e   (σ = 0)
///
/// Along closed-loop solutions ``dV/dt = −γ V − c0 |σ|² − √λ ≤ −γ V`` wherever ``σ ≠ 0``,
/// so ``V`` decays at least like ``exp(−γ t)``. The gain is evaluated without cancellation
/// and stays finite for ``|σ|`` from 1e-150 to 1e150.
///
/// Parameters
/// ----------
/// gamma : float, optional
///     The decay rate ``γ ∈ (0, 1]`` (eq 32 holds only there); default 0.2.
/// c0 : float, optional
///     The extra gain ``c0 > 0`` of eq 11; default 0.2.
///
/// Raises
/// ------
/// InvalidParameterError
///     For ``gamma`` outside ``(0, 1]`` or ``c0 <= 0`` (also a ``ValueError``).
///
/// Examples
/// --------
/// >>> import numpy as np
/// >>> import tvset
/// >>> ctrl = tvset.FormationController(gamma=0.2, c0=0.2)
/// >>> state = np.array([-20.0, -2.0, -1.0, -2.0])
/// >>> target = np.array([-5.0, 7.0, 1.0, 0.6])
/// >>> target_rate = np.array([1.0, 0.6, 0.0, 0.0])
/// >>> u = ctrl.control(state, target, target_rate, np.zeros(2))
/// >>> u.shape
/// (2,)
/// >>> ctrl.control(np.tile(state, (5, 1)), target, target_rate, np.zeros(2)).shape
/// (5, 2)
#[pyclass(frozen, eq, module = "tvset", name = "FormationController")]
#[derive(Debug, Clone, PartialEq)]
pub struct FormationController {
    inner: CoreController,
}

#[pymethods]
impl FormationController {
    #[new]
    #[pyo3(signature = (gamma = None, c0 = None), text_signature = "(gamma=0.2, c0=0.2)")]
    fn new(gamma: Option<&Bound<'_, PyAny>>, c0: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let gamma = opt_real(gamma, "gamma")?.unwrap_or(0.2);
        let c0 = opt_real(c0, "c0")?.unwrap_or(0.2);
        Ok(FormationController { inner: core(CoreController::new(gamma, c0))? })
    }

    /// The decay rate ``γ`` of the comparison system (eq 33).
    #[getter]
    fn gamma(&self) -> f64 {
        self.inner.gamma()
    }

    /// The gain ``c0`` of eq 11.
    #[getter]
    fn c0(&self) -> f64 {
        self.inner.c0()
    }

    /// The control ``u`` of eq 11 (with eqs 30–33) for states tracking their targets.
    ///
    /// Parameters
    /// ----------
    /// state : array_like, shape (N, 4) or (4,)
    ///     Follower states ``η = [x, y, ẋ, ẏ]`` (eq 25).
    /// target : array_like, shape (N, 4) or (4,)
    ///     Targets ``p = [x_L + l_x, y_L + l_y, ẋ_L, ẏ_L]`` (eq 28), or the limit-cycle
    ///     reference while avoiding an obstacle (eq 37).
    /// target_rate : array_like, shape (N, 4) or (4,)
    ///     The targets' time derivatives ``ṗ``.
    /// feedforward : array_like, shape (N, 2) or (2,)
    ///     The feed-forward ``u_e`` (the leader's acceleration for eq 28).
    ///
    /// Returns
    /// -------
    /// numpy.ndarray of shape (N, 2) or (2,)
    ///     The controls ``[u_x, u_y]``. A ``(k,)`` argument is broadcast against ``(N, k)``
    ///     ones; the result is ``(2,)`` only when every argument is a single row.
    ///
    /// Notes
    /// -----
    /// C-contiguous float64 arrays are read in place (no copy); other layouts and dtypes are
    /// converted to float64 once. The result array is allocated once and filled in Rust with
    /// the GIL released, four rows at a time; large batches (from 65,536 rows) are spread over
    /// the cores. Every row equals the single-row call bit for bit, whatever the layout, the
    /// broadcasting or the number of threads.
    ///
    /// Accurate for every finite input, of any magnitude: where eq 11's squares would
    /// overflow or underflow it is evaluated rescaled by a power of two (so scaling every
    /// argument by ``2**j``, ``j >= 0``, scales the result by ``2**j`` bit for bit).
    ///
    /// Raises
    /// ------
    /// ValueError
    ///     For wrong shapes or mismatched ``N``; ``InvalidParameterError`` for NaN or inf, and
    ///     naming the row where the control itself exceeds float64.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> ctrl = tvset.FormationController()
    /// >>> ctrl.control([1.0, 2.0, 0.0, 0.0], [1.0, 2.0, 0.0, 0.0], [0.0] * 4, [0.5, -0.5]).tolist()
    /// [0.5, -0.5]
    fn control<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        target: &Bound<'py, PyAny>,
        target_rate: &Bound<'py, PyAny>,
        feedforward: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        // Read in place where the arguments already are C-contiguous float64 arrays.
        let x = RowsView::<4>::extract(state, "state")?;
        let p = RowsView::<4>::extract(target, "target")?;
        let dp = RowsView::<4>::extract(target_rate, "target_rate")?;
        let ue = RowsView::<2>::extract(feedforward, "feedforward")?;
        let batches: [(&str, bool, usize, &[usize]); 4] = [
            (x.view.name, x.single, x.len(), &x.view.shape),
            (p.view.name, p.single, p.len(), &p.view.shape),
            (dp.view.name, dp.single, dp.len(), &dp.view.shape),
            (ue.view.name, ue.single, ue.len(), &ue.view.shape),
        ];
        let mut n: Option<(&str, usize, &[usize])> = None;
        for (name, single, len, shape) in batches {
            if single {
                continue;
            }
            match n {
                None => n = Some((name, len, shape)),
                Some((first, m, first_shape)) if m != len => {
                    return Err(PyValueError::new_err(format!(
                        "{first} and {name} disagree on N: shapes {} and {}",
                        fmt_shape(first_shape),
                        fmt_shape(shape)
                    )))
                }
                Some(_) => {}
            }
        }
        let count = n.map_or(1, |(_, m, _)| m);
        // The result, allocated once by numpy; the core writes into it.
        let out = if n.is_none() {
            PyArray1::<f64>::zeros(py, 2, false).into_any().cast_into::<PyArrayDyn<f64>>()?
        } else {
            PyArray2::<f64>::zeros(py, [count, 2], false).into_any().cast_into::<PyArrayDyn<f64>>()?
        };
        {
            let mut rw = out.try_readwrite()?;
            let dst = rw.as_slice_mut().map_err(|e| PyRuntimeError::new_err(format!("result: {e}")))?;
            let (xs, ps, dps, ues) = (x.view.as_slice()?, p.view.as_slice()?, dp.view.as_slice()?, ue.view.as_slice()?);
            let arg4 = |name: &'static str, single: bool, data| {
                if single {
                    BatchRows::<4>::broadcast(name, data)
                } else {
                    BatchRows::<4>::rows(name, data)
                }
            };
            let args = (
                core(arg4("state", x.single, xs))?,
                core(arg4("target", p.single, ps))?,
                core(arg4("target_rate", dp.single, dps))?,
                core(if ue.single {
                    BatchRows::broadcast("feedforward", ues)
                } else {
                    BatchRows::rows("feedforward", ues)
                })?,
            );
            let c = self.inner;
            // NaN or inf input, and finite input whose control overflows float64, are errors
            // naming the argument and index (or the row): never a silent inf or NaN.
            core(py.detach(|| c.control_batch(args.0, args.1, args.2, args.3, dst)))?;
        }
        Ok(out.into_any())
    }

    fn __repr__(&self) -> String {
        format!("FormationController(gamma={:?}, c0={:?})", self.inner.gamma(), self.inner.c0())
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (f64, f64))> {
        let c = slf.get().inner;
        Ok((slf.get_type().into_any(), (c.gamma(), c.c0())))
    }
}
