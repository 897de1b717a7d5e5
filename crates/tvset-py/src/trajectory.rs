//! `tvset.Quintic`: the quintic transition curves of eq 35.

use nalgebra::Vector2;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use tvset_core::quintic::{Kinematics, Quintic as CoreQuintic};

use crate::arrays::{check_alloc, check_results, f64_array, fixed, real, scalar_or_vector};
use crate::errors::{core, PyTvsetError};

fn kinematics(rows: &[[f64; 2]; 3]) -> Kinematics {
    Kinematics::new(Vector2::from(rows[0]), Vector2::from(rows[1]), Vector2::from(rows[2]))
}

fn nested(rows: &[[f64; 2]; 3]) -> String {
    let parts: Vec<String> = rows.iter().map(|r| format!("[{:?}, {:?}]", r[0], r[1])).collect();
    format!("[{}]", parts.join(", "))
}

/// A planar quintic joining two kinematic states over ``[t0, t1]`` (eq 35).
///
/// Per axis ``x(t) = Σ_{k=0..5} a_k (t − t0)^k``, fixed by position, velocity and acceleration
/// at ``t0`` and at ``t1``. The closed form is evaluated in normalised time, where it is well
/// conditioned; outside ``[t0, t1]`` the polynomial is extrapolated.
///
/// Parameters
/// ----------
/// t0, t1 : float
///     Start and end times, ``t1 > t0``.
/// start, end : array_like, shape (3, 2)
///     The boundary conditions; rows are position, velocity and acceleration ``(x, y)``.
///
/// Raises
/// ------
/// InvalidParameterError
///     For ``t1 <= t0`` or non-finite data (also a ``ValueError``).
/// ValueError
///     If ``start`` or ``end`` does not have shape (3, 2).
///
/// Examples
/// --------
/// >>> import numpy as np
/// >>> import tvset
/// >>> start = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]
/// >>> end = [[2.0, 1.0], [1.0, 0.5], [0.0, 0.0]]
/// >>> q = tvset.Quintic(0.0, 2.0, start, end)
/// >>> pos, vel, acc = q.eval(2.0)
/// >>> pos.tolist(), vel.tolist()
/// ([2.0, 1.0], [1.0, 0.5])
/// >>> pos, vel, acc = q.eval(np.linspace(0.0, 2.0, 5))
/// >>> pos.shape
/// (5, 2)
#[pyclass(frozen, eq, module = "tvset", name = "Quintic")]
#[derive(Debug, Clone, PartialEq)]
pub struct Quintic {
    inner: CoreQuintic,
    start: [[f64; 2]; 3],
    end: [[f64; 2]; 3],
}

#[pymethods]
impl Quintic {
    #[new]
    fn new(
        t0: &Bound<'_, PyAny>,
        t1: &Bound<'_, PyAny>,
        start: &Bound<'_, PyAny>,
        end: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (t0, t1) = (real(t0, "t0")?, real(t1, "t1")?);
        let s = fixed::<3, 2>(start, "start")?;
        let e = fixed::<3, 2>(end, "end")?;
        let inner = core(CoreQuintic::new(t0, t1, &kinematics(&s), &kinematics(&e)))?;
        // A duration so short (or states so far apart) that the coefficients overflow would
        // make every evaluation inf or NaN: refuse it here, naming the duration.
        if !inner.coefficients().iter().all(|c| c.x.is_finite() && c.y.is_finite()) {
            return Err(PyTvsetError(tvset_core::Error::invalid(
                "t1 - t0",
                format!("{:?}", t1 - t0),
                "a duration (and states) for which the quintic's coefficients are finite float64 values",
            ))
            .into());
        }
        Ok(Quintic { inner, start: s, end: e })
    }

    /// The start time ``t0``.
    #[getter]
    fn t0(&self) -> f64 {
        self.inner.t0()
    }

    /// The end time ``t1``.
    #[getter]
    fn t1(&self) -> f64 {
        self.inner.t1()
    }

    /// The duration ``T = t1 − t0``.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// The start conditions as a new ``(3, 2)`` array (position, velocity, acceleration).
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        f64_array(py, &[3, 2], self.start.iter().flatten().copied().collect())
    }

    /// The end conditions as a new ``(3, 2)`` array (position, velocity, acceleration).
    #[getter]
    fn end<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        f64_array(py, &[3, 2], self.end.iter().flatten().copied().collect())
    }

    /// The coefficients ``a_k`` of eq 35 as a ``(6, 2)`` array: row ``k`` multiplies
    /// ``(t − t0)^k``, columns are the ``x`` and ``y`` axes.
    #[getter]
    fn coefficients<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = self.inner.coefficients();
        f64_array(py, &[6, 2], c.iter().flat_map(|v| [v.x, v.y]).collect())
    }

    /// Position, velocity and acceleration at times ``t``.
    ///
    /// Parameters
    /// ----------
    /// t : float or array_like, shape (N,)
    ///     Times (extrapolated outside ``[t0, t1]``).
    ///
    /// Returns
    /// -------
    /// pos, vel, acc : numpy.ndarray
    ///     Each of shape (N, 2) for an array ``t`` and (2,) for a scalar.
    ///
    /// Examples
    /// --------
    /// >>> import tvset
    /// >>> q = tvset.Quintic(1.0, 3.0, [[0, 0], [0, 0], [0, 0]], [[1, 2], [0, 0], [0, 0]])
    /// >>> pos, vel, acc = q.eval(2.0)  # half way, by symmetry
    /// >>> pos.tolist()
    /// [0.5, 1.0]
    fn eval<'py>(&self, py: Python<'py>, t: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let (times, scalar) = scalar_or_vector(t, "t")?;
        let q = self.inner;
        let n = times.len();
        check_alloc(py, "t", &[n], 6 * n as u128)?;
        let (pos, vel, acc) = py.detach(|| {
            let mut pos = Vec::with_capacity(2 * n);
            let mut vel = Vec::with_capacity(2 * n);
            let mut acc = Vec::with_capacity(2 * n);
            for &ti in &times {
                let k = q.eval(ti);
                pos.extend_from_slice(&[k.pos.x, k.pos.y]);
                vel.extend_from_slice(&[k.vel.x, k.vel.y]);
                acc.extend_from_slice(&[k.acc.x, k.acc.y]);
            }
            (pos, vel, acc)
        });
        for (what, v) in [("the position", &pos), ("the velocity", &vel), ("the acceleration", &acc)] {
            let rows: Vec<[f64; 2]> = v.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
            check_results("t", &times, &rows, what)?;
        }
        let shape: &[usize] = if scalar { &[2] } else { &[n, 2] };
        PyTuple::new(py, [f64_array(py, shape, pos)?, f64_array(py, shape, vel)?, f64_array(py, shape, acc)?])
    }

    fn __repr__(&self) -> String {
        format!(
            "Quintic(t0={:?}, t1={:?}, start={}, end={})",
            self.inner.t0(),
            self.inner.t1(),
            nested(&self.start),
            nested(&self.end)
        )
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let q = slf.get();
        let args = PyTuple::new(
            py,
            [
                q.inner.t0().into_pyobject(py)?.into_any(),
                q.inner.t1().into_pyobject(py)?.into_any(),
                q.start(py)?,
                q.end(py)?,
            ],
        )?;
        Ok((slf.get_type().into_any(), args))
    }
}
