//! Argument extraction: any array-like of a real numeric dtype becomes a contiguous `f64`
//! buffer with its shape; outputs become fresh numpy arrays.
//!
//! The conversion goes through numpy itself (`numpy.asarray`, then `numpy.require` with
//! dtype `float64` and the C-contiguous and aligned flags), so lists, tuples, scalars, float32,
//! integer dtypes, byte-swapped and non-contiguous arrays are all accepted (a flat list or
//! tuple of Python floats is read directly, to the same array). [`F64Array`] copies
//! the data into a Rust `Vec` while the GIL is held, so the computation that follows can release
//! the GIL without any Python thread being able to modify what it reads. [`F64View`] (the large
//! batches of `FormationController.control`) instead reads a C-contiguous float64 argument in
//! place, and numpy's converted copy of any other argument, as numpy's own functions do.
//!
//! Before anything is copied, the size of the copy is checked against [`memory_limit`]
//! ([`check_alloc`]): an argument (or a requested result) that would need more memory than the
//! machine has is an `InvalidParameterError` naming the argument and its shape, never a
//! `MemoryError` or an aborted process. Scalar arguments go through [`real`] and [`integer`],
//! which reject booleans, strings, complex numbers and `None` with a `TypeError` naming the
//! argument, and integers too large for their target with an `InvalidParameterError`.

use std::fmt::Write as _;
use std::sync::OnceLock;

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyInt, PyList, PyTuple};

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

/// `obj` (any array-like of a float or integer dtype) as a C-contiguous, aligned float64 numpy
/// array: `obj` itself if it already is one, else numpy's converted copy.
///
/// # Errors
/// `TypeError` for non-numeric dtypes (strings, objects, complex, bool, datetimes),
/// `ValueError` for sequences numpy cannot make an array of (ragged lists), and an
/// `InvalidParameterError` naming `name` for a copy larger than [`memory_limit`].
pub fn f64_ndarray<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = obj.py();
    if let Some(arr) = float_sequence(obj) {
        return Ok(arr);
    }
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
    // Check the size of the float64 copy before numpy (or Rust) tries to make it: a
    // broadcast view of 10¹² rows costs nothing until it is copied.
    let shape: Vec<usize> = arr.getattr(intern!(py, "shape"))?.extract()?;
    let elements = shape.iter().fold(1u128, |acc, &n| acc.saturating_mul(n as u128));
    check_alloc(py, name, &shape, elements)?;
    let f64_dtype = np.getattr(intern!(py, "float64"))?;
    let converted = np.call_method1(intern!(py, "require"), (arr, f64_dtype, intern!(py, "CA")))?;
    Ok(converted.cast_into::<PyArrayDyn<f64>>()?)
}

/// A list or tuple (exactly: not a subclass) whose items are all exactly Python floats, as
/// the 1-D float64 array `numpy.asarray` makes of it (the same values, signs of zeros and NaNs
/// included), without numpy's calls: one state of a control loop passed as
/// `[x, y, vx, vy]` took 45 µs per `FormationController.control` call through them against
/// 3.4 µs for arrays. `None` for anything else (numpy converts it).
fn float_sequence<'py>(obj: &Bound<'py, PyAny>) -> Option<Bound<'py, PyArrayDyn<f64>>> {
    fn floats<'py>(items: impl ExactSizeIterator<Item = Bound<'py, PyAny>>) -> Option<Vec<f64>> {
        let mut v = Vec::with_capacity(items.len());
        for item in items {
            if !item.is_exact_instance_of::<PyFloat>() {
                return None;
            }
            v.push(item.cast::<PyFloat>().ok()?.value());
        }
        Some(v)
    }
    let v = if obj.is_exact_instance_of::<PyList>() {
        floats(obj.cast::<PyList>().ok()?.iter())?
    } else if obj.is_exact_instance_of::<PyTuple>() {
        floats(obj.cast::<PyTuple>().ok()?.iter())?
    } else {
        return None;
    };
    Some(numpy::PyArray1::from_vec(obj.py(), v).to_dyn().clone())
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
        let converted = f64_ndarray(obj, name)?;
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

/// A real-valued array argument read in place: a C-contiguous, aligned, native-endian float64
/// numpy array is borrowed as it is; anything else (lists, other dtypes, byte-swapped,
/// Fortran-ordered and strided arrays) is converted once by numpy ([`f64_ndarray`]) and the
/// converted array borrowed.
///
/// The buffer is read after the GIL is released, as numpy's own functions read theirs: another
/// Python thread writing into the same array meanwhile leaves the result unspecified.
#[derive(Debug)]
pub struct F64View<'py> {
    /// The argument's name, for error messages.
    pub name: &'static str,
    /// The shape.
    pub shape: Vec<usize>,
    data: PyReadonlyArrayDyn<'py, f64>,
}

impl<'py> F64View<'py> {
    /// Converts `obj` as [`F64Array::extract`] does, without a copy where it can.
    ///
    /// # Errors
    /// As [`f64_ndarray`].
    pub fn extract(obj: &Bound<'py, PyAny>, name: &'static str) -> PyResult<Self> {
        let direct = obj
            .cast::<PyArrayDyn<f64>>()
            .ok()
            .filter(|a| a.is_c_contiguous() && a.is_aligned() && a.dtype().is_native_byteorder() != Some(false));
        let arr = match direct {
            Some(a) => a.clone(),
            None => f64_ndarray(obj, name)?,
        };
        let data = arr.try_readonly()?;
        // Checked once here, so `as_slice` cannot fail later.
        data.as_slice().map_err(|e| PyRuntimeError::new_err(format!("{name}: {e}")))?;
        Ok(F64View { name, shape: arr.shape().to_vec(), data })
    }

    /// The values in C order.
    pub fn as_slice(&self) -> PyResult<&[f64]> {
        self.data.as_slice().map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", self.name)))
    }
}

/// A batch argument of rows of length `K` read in place ([`F64View`]): an `(N, K)` array, or
/// one `(K,)` row (`single`, broadcast against the others).
#[derive(Debug)]
pub struct RowsView<'py, const K: usize> {
    /// The values.
    pub view: F64View<'py>,
    /// Whether the argument was one `(K,)` row.
    pub single: bool,
}

/// Whether `shape` is one row `(K,)` (else it is `(N, K)`); a `ValueError` naming the
/// argument for any other shape.
fn single_row<const K: usize>(shape: &[usize], name: &str) -> PyResult<bool> {
    match shape {
        [k] if *k == K => Ok(true),
        [_, k] if *k == K => Ok(false),
        other => {
            Err(PyValueError::new_err(format!("{name} must have shape (N, {K}) or ({K},), got {}", fmt_shape(other))))
        }
    }
}

impl<'py, const K: usize> RowsView<'py, K> {
    /// Converts `obj`, which must have shape `(N, K)` or `(K,)` (finiteness is the caller's
    /// check, e.g. the core's batch functions).
    pub fn extract(obj: &Bound<'py, PyAny>, name: &'static str) -> PyResult<Self> {
        let view = F64View::extract(obj, name)?;
        let single = single_row::<K>(&view.shape, name)?;
        Ok(RowsView { view, single })
    }

    /// The number of rows (1 for a single row).
    pub fn len(&self) -> usize {
        self.view.shape.first().map_or(0, |&n| if self.single { 1 } else { n })
    }
}

/// The most memory one argument's float64 copy or one result may take: half the machine's
/// physical memory (`os.sysconf`), or 1 TiB where that is not available (Windows).
pub fn memory_limit(py: Python<'_>) -> u128 {
    static LIMIT: OnceLock<u128> = OnceLock::new();
    *LIMIT.get_or_init(|| physical_memory(py).map_or(1u128 << 40, |b| b / 2))
}

fn physical_memory(py: Python<'_>) -> Option<u128> {
    let os = py.import(intern!(py, "os")).ok()?;
    let get = |key: &str| -> Option<u128> {
        let v: i64 = os.call_method1(intern!(py, "sysconf"), (key,)).ok()?.extract().ok()?;
        u128::try_from(v).ok().filter(|&v| v > 0)
    };
    Some(get("SC_PHYS_PAGES")? * get("SC_PAGE_SIZE")?)
}

/// Fails with an `InvalidParameterError` naming `name` and `shape` if `elements` float64
/// values (an argument's copy or a result) would take more than [`memory_limit`].
pub fn check_alloc(py: Python<'_>, name: &str, shape: &[usize], elements: u128) -> PyResult<()> {
    check_bytes(py, name, &format!("an array of shape {}", fmt_shape(shape)), elements.saturating_mul(8), "")
}

/// Fails with an `InvalidParameterError` naming `name` and `value` if `bytes` exceed
/// [`memory_limit`]; `hint` (if any) says what to do instead.
pub fn check_bytes(py: Python<'_>, name: &str, value: &str, bytes: u128, hint: &str) -> PyResult<()> {
    let limit = memory_limit(py);
    if bytes <= limit {
        return Ok(());
    }
    Err(PyTvsetError(tvset_core::Error::invalid(
        name,
        value,
        format!(
            "too large: it needs {:.3e} bytes, more than the limit of {:.3e} bytes (half of this machine's memory){hint}",
            bytes as f64, limit as f64
        ),
    ))
    .into())
}

/// `repr(obj)`, shortened to at most 60 characters, for error messages.
pub fn short_repr(obj: &Bound<'_, PyAny>) -> String {
    let text = obj.repr().map(|r| r.to_string()).unwrap_or_else(|_| "<unprintable>".to_owned());
    if text.chars().count() <= 60 {
        text
    } else {
        let head: String = text.chars().take(57).collect();
        format!("{head}...")
    }
}

/// The name of `obj`'s type (`?` if it has none), for error messages.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".to_owned())
}

/// A `TypeError`: ``{name} must be {what}, got {type} {repr}`` (the repr shortened).
pub fn not_a(obj: &Bound<'_, PyAny>, name: &str, what: &str) -> PyErr {
    PyTypeError::new_err(format!("{name} must be {what}, got {} {}", type_name(obj), short_repr(obj)))
}

/// Whether `obj` is a Python or numpy boolean (which [`real`] and [`integer`] refuse, as the
/// array arguments refuse bool arrays).
fn is_bool(obj: &Bound<'_, PyAny>) -> bool {
    if obj.is_instance_of::<PyBool>() {
        return true;
    }
    let py = obj.py();
    obj.getattr(intern!(py, "dtype"))
        .and_then(|d| d.getattr(intern!(py, "kind")))
        .and_then(|k| k.extract::<String>())
        .is_ok_and(|k| k == "b")
}

/// A real scalar argument: a Python `int` or `float`, a numpy integer or float scalar, a 0-d
/// array of such a dtype, or any object with `__float__` (`fractions.Fraction`, ...). NaN and
/// ±inf pass through (the core's checks name them).
///
/// # Errors
/// `TypeError` naming `name` for booleans, strings, complex numbers, `None` and other
/// non-numbers; `ValueError` for an array of more than one element;
/// `InvalidParameterError` for an integer beyond float64's range.
pub fn real(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    let py = obj.py();
    if is_bool(obj) {
        return Err(not_a(obj, name, "a real number (not a bool)"));
    }
    if obj.is_instance_of::<PyFloat>() {
        return obj.extract::<f64>();
    }
    if obj.is_instance_of::<PyInt>() {
        return obj.extract::<f64>().map_err(|_| {
            PyTvsetError(tvset_core::Error::invalid(
                name,
                short_repr(obj),
                "a number within float64's range (|x| < 1.8e308)",
            ))
            .into()
        });
    }
    if let Ok(dtype) = obj.getattr(intern!(py, "dtype")) {
        let kind: String = dtype.getattr(intern!(py, "kind"))?.extract()?;
        if !matches!(kind.as_str(), "f" | "i" | "u") {
            return Err(not_a(obj, name, "a real number (a float or integer dtype)"));
        }
        let shape: Vec<usize> = obj.getattr(intern!(py, "shape"))?.extract()?;
        if !shape.is_empty() {
            return Err(PyValueError::new_err(format!(
                "{name} must be a scalar, got an array of shape {}",
                fmt_shape(&shape)
            )));
        }
    }
    obj.extract::<f64>().map_err(|e| {
        if e.is_instance_of::<PyTypeError>(py) {
            not_a(obj, name, "a real number")
        } else {
            PyTvsetError(tvset_core::Error::invalid(
                name,
                short_repr(obj),
                "a number within float64's range (|x| < 1.8e308)",
            ))
            .into()
        }
    })
}

/// An optional [`real`]: `None` stays `None`.
pub fn opt_real(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<f64>> {
    match obj {
        Some(o) if !o.is_none() => real(o, name).map(Some),
        _ => Ok(None),
    }
}

/// An integer argument: a Python `int`, a numpy integer or anything with `__index__`.
///
/// # Errors
/// `TypeError` naming `name` for booleans, floats (even integral ones), strings and `None`;
/// `InvalidParameterError` (with `expected`) for an integer beyond `i64`.
pub fn integer(obj: &Bound<'_, PyAny>, name: &str, expected: &str) -> PyResult<i64> {
    let py = obj.py();
    if is_bool(obj) {
        return Err(not_a(obj, name, "an integer (not a bool)"));
    }
    let operator = py.import(intern!(py, "operator"))?;
    let index = operator.call_method1(intern!(py, "index"), (obj,)).map_err(|_| not_a(obj, name, "an integer"))?;
    index
        .extract::<i64>()
        .map_err(|_| PyTvsetError(tvset_core::Error::invalid(name, short_repr(&index), expected)).into())
}

/// The first non-finite value among `rows` of results, as an `InvalidParameterError` naming
/// the input row that produced it: finite input whose result overflows float64 (points at
/// ±1e308, say) is reported, never returned as inf or NaN.
pub fn check_results<const M: usize>(
    name: &str,
    inputs: &[impl std::fmt::Debug],
    results: &[[f64; M]],
    what: &str,
) -> PyResult<()> {
    match results.iter().position(|r| r.iter().any(|v| !v.is_finite())) {
        None => Ok(()),
        Some(i) => {
            let input = inputs.get(i).map(|v| format!("{v:?}")).unwrap_or_default();
            let got = results.get(i).map(|r| format!("{r:?}")).unwrap_or_default();
            Err(PyTvsetError(tvset_core::Error::invalid(
                format!("{name}[{i}]"),
                input,
                format!("{what} overflows float64 there (got {got}); use coordinates of moderate magnitude"),
            ))
            .into())
        }
    }
}

/// A batch of rows of length `K`: an `(N, K)` array, or one `(K,)` row (`single`).
#[derive(Debug, Clone)]
pub struct Rows<const K: usize> {
    /// The rows.
    pub rows: Vec<[f64; K]>,
    /// Whether the argument was one `(K,)` row (the result is then unbatched too).
    pub single: bool,
}

impl<const K: usize> Rows<K> {
    /// Converts `obj`, which must have shape `(N, K)` or `(K,)` and be finite.
    pub fn extract(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<Self> {
        let arr = F64Array::extract(obj, name)?;
        let single = single_row::<K>(&arr.shape, name)?;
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
        Ok(Rows { rows, single })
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

/// [`f64_array`], read-only (`writeable` cleared): a copy of a value that writing into would
/// not change (a scenario's arrays), so that such a write raises instead of doing nothing.
pub fn readonly_f64_array<'py>(py: Python<'py>, shape: &[usize], data: Vec<f64>) -> PyResult<Bound<'py, PyAny>> {
    let arr = f64_array(py, shape, data)?;
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item(intern!(py, "write"), false)?;
    arr.call_method(intern!(py, "setflags"), (), Some(&kwargs))?;
    Ok(arr)
}

/// A bool argument: a Python `bool` or a 0-d numpy bool (`np.True_`), else a `TypeError`
/// naming `name` (an int or a str is not taken for a truth value).
pub fn bool_arg(p: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    let is_numpy_bool = p
        .getattr(intern!(p.py(), "dtype"))
        .and_then(|d| d.getattr(intern!(p.py(), "kind")))
        .and_then(|k| k.extract::<String>())
        .is_ok_and(|k| k == "b")
        && p.getattr(intern!(p.py(), "ndim")).and_then(|n| n.extract::<usize>()).is_ok_and(|n| n == 0);
    if p.is_instance_of::<PyBool>() || is_numpy_bool {
        p.is_truthy()
    } else {
        Err(not_a(p, name, "a bool"))
    }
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
