//! Argument extraction: any array-like of a real numeric dtype becomes a contiguous `f64`
//! buffer with its shape; outputs become fresh numpy arrays.
//!
//! The conversion goes through numpy itself (`numpy.asarray`, then `numpy.require` with
//! dtype `float64` and the C-contiguous and aligned flags), so lists, tuples, scalars, float32,
//! integer dtypes, byte-swapped and non-contiguous arrays are all accepted. The data are copied
//! into a Rust `Vec` while the GIL is held, so the computation that follows can release the GIL
//! without any Python thread being able to modify what it reads.

use std::fmt::Write as _;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat};

use crate::errors::PyTvsetError;

/// Formats a shape the way Python prints a tuple: `()`, `(2,)`, `(3, 3)`.
pub fn fmt_shape(shape: &[usize]) -> String {
    match shape {
        [] => "()".to_owned(),
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

/// A real-valued array argument, copied into a contiguous `f64` buffer (row-major).
#[derive(Debug, Clone)]
pub struct F64Array {
    /// The argument's name, for error messages.
    pub name: &'static str,
    /// The shape.
    pub shape: Vec<usize>,
    /// The values in C order.
    pub data: Vec<f64>,
}

impl F64Array {
    /// Converts `obj` (any array-like of a float or integer dtype).
    ///
    /// # Errors
    /// `TypeError` for non-numeric dtypes (strings, objects, complex, bool, datetimes),
    /// `ValueError` for sequences numpy cannot make an array of (ragged lists).
    pub fn extract(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Self> {
        let py = obj.py();
        let np = py.import(intern!(py, "numpy"))?;
        let arr = np.call_method1(intern!(py, "asarray"), (obj,)).map_err(|e| {
            if e.is_instance_of::<PyValueError>(py) || e.is_instance_of::<PyTypeError>(py) {
                let msg = format!("{name} could not be converted to a numeric array: {}", e.value(py));
                if e.is_instance_of::<PyTypeError>(py) {
                    PyTypeError::new_err(msg)
                } else {
                    PyValueError::new_err(msg)
                }
            } else {
                e
            }
        })?;
        let dtype = arr.getattr(intern!(py, "dtype"))?;
        let kind: String = dtype.getattr(intern!(py, "kind"))?.extract()?;
        if !matches!(kind.as_str(), "f" | "i" | "u") {
            return Err(PyTypeError::new_err(format!(
                "{name} must be a real numeric array (a float or integer dtype), got dtype {}",
                dtype.str()?
            )));
        }
        let f64_dtype = np.getattr(intern!(py, "float64"))?;
        let converted = np.call_method1(intern!(py, "require"), (arr, f64_dtype, intern!(py, "CA")))?;
        let converted = converted.cast_into::<PyArrayDyn<f64>>()?;
        let readonly = converted.try_readonly()?;
        let shape = readonly.shape().to_vec();
        let data = readonly.as_slice().map_err(|e| PyRuntimeError::new_err(format!("{name}: {e}")))?.to_vec();
        Ok(F64Array { name, shape, data })
    }

    /// The first non-finite entry as an error naming `name[i, j]`.
    pub fn check_finite(&self) -> Result<(), PyTvsetError> {
        match self.data.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(flat) => {
                let mut idx = Vec::with_capacity(self.shape.len());
                let mut rest = flat;
                for &n in self.shape.iter().rev() {
                    let n = n.max(1);
                    idx.push(rest % n);
                    rest /= n;
                }
                idx.reverse();
                let mut label = self.name.to_owned();
                if !idx.is_empty() {
                    let parts: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
                    let _ = write!(label, "[{}]", parts.join(", "));
                }
                let value = self.data.get(flat).copied().unwrap_or(f64::NAN);
                Err(PyTvsetError(tvset_core::Error::NonFinite { name: label, value }))
            }
        }
    }
}

/// A batch of rows of length `K`: an `(N, K)` array, or one `(K,)` row (`single`).
#[derive(Debug, Clone)]
pub struct Rows<const K: usize> {
    /// The argument's name.
    pub name: &'static str,
    /// The rows.
    pub rows: Vec<[f64; K]>,
    /// Whether the argument was one `(K,)` row (the result is then unbatched too).
    pub single: bool,
}

impl<const K: usize> Rows<K> {
    /// Converts `obj`, which must have shape `(N, K)` or `(K,)` and be finite.
    pub fn extract(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Self> {
        let arr = F64Array::extract(obj, name)?;
        let single = match arr.shape.as_slice() {
            [k] if *k == K => true,
            [_, k] if *k == K => false,
            other => {
                return Err(PyValueError::new_err(format!(
                    "{name} must have shape (N, {K}) or ({K},), got {}",
                    fmt_shape(other)
                )))
            }
        };
        arr.check_finite()?;
        let rows = arr
            .data
            .chunks_exact(K)
            .map(|c| {
                let mut row = [0.0; K];
                row.copy_from_slice(c);
                row
            })
            .collect();
        Ok(Rows { name, rows, single })
    }

    /// The number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// The argument's shape: `(K,)` or `(N, K)`.
    pub fn shape(&self) -> Vec<usize> {
        if self.single {
            vec![K]
        } else {
            vec![self.rows.len(), K]
        }
    }

    /// Row `i`, or the one row of a single `(K,)` argument (broadcast).
    pub fn row(&self, i: usize) -> [f64; K] {
        if self.single {
            self.rows.first().copied().unwrap_or([0.0; K])
        } else {
            self.rows.get(i).copied().unwrap_or([0.0; K])
        }
    }
}

/// A fixed-shape finite array argument (e.g. a `(3, 2)` boundary condition).
pub fn fixed<const R: usize, const C: usize>(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[[f64; C]; R]> {
    let arr = F64Array::extract(obj, name)?;
    let ok = if R == 1 { arr.shape == [C] } else { arr.shape == [R, C] };
    if !ok {
        let expected = if R == 1 { fmt_shape(&[C]) } else { fmt_shape(&[R, C]) };
        return Err(PyValueError::new_err(format!("{name} must have shape {expected}, got {}", fmt_shape(&arr.shape))));
    }
    arr.check_finite()?;
    let mut out = [[0.0; C]; R];
    for (row, chunk) in out.iter_mut().zip(arr.data.chunks_exact(C)) {
        row.copy_from_slice(chunk);
    }
    Ok(out)
}

/// A scalar or a 1-D array argument: the values and whether it was a scalar.
pub fn scalar_or_vector(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<(Vec<f64>, bool)> {
    let arr = F64Array::extract(obj, name)?;
    let scalar = match arr.shape.len() {
        0 => true,
        1 => false,
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name} must be a scalar or have shape (N,), got {}",
                fmt_shape(&arr.shape)
            )))
        }
    };
    arr.check_finite()?;
    Ok((arr.data, scalar))
}

/// A new float64 array of `shape` holding `data` (C order).
pub fn f64_array<'py>(py: Python<'py>, shape: &[usize], data: Vec<f64>) -> PyResult<Bound<'py, PyAny>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py).into_any())
}

/// A new array of any numpy element type (`u8`, `i32`, `u32`, ...) of `shape` holding `data`
/// (C order). The buffer is moved into numpy, not copied.
pub fn typed_array<'py, T: numpy::Element>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<T>,
) -> PyResult<Bound<'py, PyAny>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py).into_any())
}

/// A new bool array of `shape` holding `data` (C order).
pub fn bool_array<'py>(py: Python<'py>, shape: &[usize], data: Vec<bool>) -> PyResult<Bound<'py, PyAny>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py).into_any())
}

/// One row per input row: `(N, M)` for a batch, `(M,)` for a single row (`M == 1` gives a
/// Python float for a single row and `(N,)` for a batch).
pub fn rows_out<'py, const M: usize>(
    py: Python<'py>,
    single: bool,
    rows: Vec<[f64; M]>,
) -> PyResult<Bound<'py, PyAny>> {
    let n = rows.len();
    if M == 1 {
        let flat: Vec<f64> = rows.into_iter().map(|r| r.first().copied().unwrap_or(f64::NAN)).collect();
        if single {
            return Ok(PyFloat::new(py, flat.first().copied().unwrap_or(f64::NAN)).into_any());
        }
        return f64_array(py, &[n], flat);
    }
    let flat: Vec<f64> = rows.into_iter().flatten().collect();
    if single {
        f64_array(py, &[M], flat)
    } else {
        f64_array(py, &[n, M], flat)
    }
}

/// Bool per row: a Python bool for a single row, a `(N,)` bool array for a batch.
pub fn bools_out(py: Python<'_>, single: bool, values: Vec<bool>) -> PyResult<Bound<'_, PyAny>> {
    if single {
        let v = values.first().copied().unwrap_or(false);
        return Ok(PyBool::new(py, v).to_owned().into_any());
    }
    let n = values.len();
    bool_array(py, &[n], values)
}

#[cfg(test)]
mod tests {
    use super::fmt_shape;

    #[test]
    fn shapes_print_like_python_tuples() {
        assert_eq!(fmt_shape(&[]), "()");
        assert_eq!(fmt_shape(&[2]), "(2,)");
        assert_eq!(fmt_shape(&[3, 3]), "(3, 3)");
    }
}
