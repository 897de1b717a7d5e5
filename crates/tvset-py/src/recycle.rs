//! Recording buffers recycled from one run to the next.
//!
//! The recorded arrays of `tvset.simulate` and `tvset.simulate_many` (`t`, `states`,
//! `leader`, `controls`, `modes`, `mode_obstacles`, `formation_error`, also stacked) are
//! numpy views of Rust buffers, each owned by a [`RecordBuffer`] set as the array's base
//! object. When numpy frees the last array or view of a buffer, the buffer
//! goes to a pool instead of back to the allocator, and the next run records into it
//! ([`tvset_core::sim::Simulation::with_buffers`]). Its memory is then already mapped: glibc
//! hands a freed recording's pages back to the kernel (its trim threshold), and each run then
//! page-faulted its recording again, about 310 faults and a quarter of the paper preset's
//! `tvset.simulate` call. A buffer is only ever reused once nothing refers to it.
//!
//! The pool keeps at most [`POOL_BYTES`] and [`POOL_COUNT`] buffers of each element type,
//! the last freed: room for a buffer is made by freeing the oldest ones.

use std::sync::{Mutex, MutexGuard};

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{Element, PyArray};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tvset_core::sim::RecordBuffers;

use crate::arrays::bool_arg;

/// The most bytes of freed recording buffers the pool keeps.
pub const POOL_BYTES: usize = 32 << 20;
/// The most buffers of each element type the pool keeps: enough for the five `f64` buffers
/// of each of a hundred runs of a batch (`simulate_many`), few enough that looking one up
/// (a scan of the list) stays well under a microsecond.
pub const POOL_COUNT: usize = 512;

/// Freed recording buffers, by element type, and their bytes in all.
pub struct Pool {
    f64s: Vec<Vec<f64>>,
    u8s: Vec<Vec<u8>>,
    i32s: Vec<Vec<i32>>,
    bytes: usize,
}

static POOL: Mutex<Pool> = Mutex::new(Pool { f64s: Vec::new(), u8s: Vec::new(), i32s: Vec::new(), bytes: 0 });

/// The pool (a panic while it was held cannot leave it inconsistent: every update is one
/// push or removal and its byte count).
fn pool() -> MutexGuard<'static, Pool> {
    POOL.lock().unwrap_or_else(|e| e.into_inner())
}

/// What a [`RecordBuffer`] holds.
pub enum Data {
    F64(ArrayD<f64>),
    U8(ArrayD<u8>),
    I32(ArrayD<i32>),
    /// Given back to the pool (while it is dropped).
    Gone,
}

/// An element type of the recording.
pub trait Recorded: Element + Sized {
    fn list(p: &mut Pool) -> &mut Vec<Vec<Self>>;
    fn wrap(a: ArrayD<Self>) -> Data;
    fn unwrap(d: &Data) -> Option<&ArrayD<Self>>;
}

macro_rules! recorded {
    ($t:ty, $field:ident, $variant:ident) => {
        impl Recorded for $t {
            fn list(p: &mut Pool) -> &mut Vec<Vec<Self>> {
                &mut p.$field
            }
            fn wrap(a: ArrayD<Self>) -> Data {
                Data::$variant(a)
            }
            fn unwrap(d: &Data) -> Option<&ArrayD<Self>> {
                match d {
                    Data::$variant(a) => Some(a),
                    _ => None,
                }
            }
        }
    };
}
recorded!(f64, f64s, F64);
recorded!(u8, u8s, U8);
recorded!(i32, i32s, I32);

/// A pooled buffer of `len` elements or more (the smallest that holds `len`, if it is at most
/// twice that: a small recording does not keep a large buffer; of those, the last freed),
/// else an empty one.
fn take<T: Recorded>(len: usize) -> Vec<T> {
    if len == 0 {
        return Vec::new();
    }
    let mut p = pool();
    let list = T::list(&mut p);
    let best = list
        .iter()
        .enumerate()
        .rev()
        .filter(|(_, v)| v.capacity() >= len && v.capacity() / 2 <= len)
        .min_by_key(|(_, v)| v.capacity())
        .map(|(i, _)| i);
    match best {
        Some(i) => {
            // (`remove`, not `swap_remove`: the list stays in the order freed, oldest first.)
            let v = list.remove(i);
            p.bytes -= v.capacity() * std::mem::size_of::<T>();
            v
        }
        None => Vec::new(),
    }
}

/// Gives `v` to the pool, freeing the oldest buffers there to make room (of its own type
/// first, for the count, then of any, for the bytes): the pool holds the last runs' buffers,
/// not those of a large run long gone. A buffer larger than the whole pool is freed.
fn give<T: Recorded>(v: Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes == 0 || bytes > POOL_BYTES {
        return;
    }
    let mut p = pool();
    while T::list(&mut p).len() >= POOL_COUNT && evict_oldest::<T>(&mut p).is_some() {}
    while p.bytes + bytes > POOL_BYTES {
        // The oldest of this type, else of the others (all three cannot be empty here: the
        // pool's bytes are theirs, and `bytes` alone fits).
        let freed = evict_oldest::<T>(&mut p)
            .or_else(|| evict_oldest::<f64>(&mut p))
            .or_else(|| evict_oldest::<i32>(&mut p))
            .or_else(|| evict_oldest::<u8>(&mut p));
        if freed.is_none() {
            break;
        }
    }
    p.bytes += bytes;
    T::list(&mut p).push(v);
}

/// Frees the oldest pooled buffer of type `T`, if any: its bytes.
fn evict_oldest<T: Recorded>(p: &mut Pool) -> Option<usize> {
    let list = T::list(p);
    if list.is_empty() {
        return None;
    }
    let bytes = list.remove(0).capacity() * std::mem::size_of::<T>();
    p.bytes -= bytes;
    Some(bytes)
}

/// Buffers from the pool for a run of `q` followers recording `n_records` times.
pub fn buffers(q: usize, n_records: Option<u64>) -> RecordBuffers {
    let Some([t, states, leader, controls, modes, obstacles, error]) =
        n_records.and_then(|n| usize::try_from(n).ok()).and_then(|n| RecordBuffers::lengths(q, n))
    else {
        return RecordBuffers::default();
    };
    RecordBuffers {
        t: take(t),
        states: take(states),
        leader: take(leader),
        controls: take(controls),
        modes: take(modes),
        mode_obstacles: take(obstacles),
        formation_error: take(error),
    }
}

/// `len` zeros in a pooled buffer where the pool has one that fits ([`take`]'s rule), else in
/// a new one (on huge pages where large: `tvset_core::sim::zeroed_recording`).
pub fn zeroed<T: Recorded + Default + Clone>(len: usize) -> Vec<T> {
    let mut v = take::<T>(len);
    if v.capacity() == 0 {
        return tvset_core::sim::zeroed_recording(len);
    }
    v.clear();
    v.resize(len, T::default());
    v
}

/// Gives a run's recording buffers to the pool.
pub fn give_buffers(b: RecordBuffers) {
    let RecordBuffers { t, states, leader, controls, modes, mode_obstacles, formation_error } = b;
    give(t);
    give(states);
    give(leader);
    give(controls);
    give(modes);
    give(mode_obstacles);
    give(formation_error);
}

/// The owner of one recorded array's buffer (the array's `base`); freed, it gives the buffer
/// to the pool.
#[pyclass(frozen, module = "tvset._tvset")]
pub struct RecordBuffer {
    data: Data,
}

impl Drop for RecordBuffer {
    fn drop(&mut self) {
        match std::mem::replace(&mut self.data, Data::Gone) {
            Data::F64(a) => give(a.into_raw_vec_and_offset().0),
            Data::U8(a) => give(a.into_raw_vec_and_offset().0),
            Data::I32(a) => give(a.into_raw_vec_and_offset().0),
            Data::Gone => {}
        }
    }
}

/// A numpy array of `shape` over `data` (C order), whose buffer returns to the pool when numpy
/// frees it.
pub fn array<'py, T: Recorded>(py: Python<'py>, shape: &[usize], data: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    let owner = Bound::new(py, RecordBuffer { data: T::wrap(arr) })?;
    let Some(arr) = T::unwrap(&owner.get().data) else {
        return Err(PyRuntimeError::new_err("a recording buffer of the wrong type (a bug in tvset)"));
    };
    // SAFETY: `arr` lives in `owner`, which becomes the array's base object and so outlives
    // it (and every view of it, whose base chain ends at it); nothing moves, resizes or
    // reallocates `arr` until `owner` is dropped (`owner` is frozen; only `Drop` takes the
    // buffer out, once the last array over it is gone). numpy writes through the array
    // only into the buffer's elements.
    #[allow(unsafe_code)]
    let view = unsafe { PyArray::borrow_from_array(arr, owner.clone().into_any()) };
    Ok(view.into_any())
}

/// The recording buffers tvset keeps for later runs (see :func:`tvset.simulate`, Notes):
/// ``{"buffers": count, "bytes": total}`` before the call. With ``clear=True`` they are freed
/// (the memory goes back to the allocator; later runs allocate afresh).
///
/// Parameters
/// ----------
/// clear : bool, optional
///     Free the kept buffers (default ``False``: only report them).
///
/// Returns
/// -------
/// dict
///     ``buffers`` (int) and ``bytes`` (int), as they were before any clearing.
///
/// Examples
/// --------
/// >>> import tvset
/// >>> r = tvset.simulate(tvset.Scenario.paper(), t_end=1.0)
/// >>> del r  # its seven recorded arrays go to the pool
/// >>> tvset.recycled_buffers()["buffers"] >= 7
/// True
/// >>> _ = tvset.recycled_buffers(clear=True)
/// >>> tvset.recycled_buffers()
/// {'buffers': 0, 'bytes': 0}
#[pyfunction]
#[pyo3(signature = (clear = None), text_signature = "(clear=False)")]
pub fn recycled_buffers<'py>(py: Python<'py>, clear: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyDict>> {
    let clear = clear.map_or(Ok(false), |c| bool_arg(c, "clear"))?;
    let freed;
    let (count, bytes) = {
        let mut p = pool();
        let stats = (p.f64s.len() + p.u8s.len() + p.i32s.len(), p.bytes);
        // Freed outside the lock, with the GIL released.
        freed = clear.then(|| (std::mem::take(&mut p.f64s), std::mem::take(&mut p.u8s), std::mem::take(&mut p.i32s)));
        if clear {
            p.bytes = 0;
        }
        stats
    };
    py.detach(|| drop(freed));
    let d = PyDict::new(py);
    d.set_item("buffers", count)?;
    d.set_item("bytes", bytes)?;
    Ok(d)
}
