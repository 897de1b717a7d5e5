//! `tvset.simulate_many(..., stack=True)`: a batch's recordings copied, run by run and from
//! the worker threads, into arrays with a leading scenario axis.
//!
//! Each run records into buffers that an earlier run of the batch handed back once its rows
//! were copied (`tvset_core::batch::simulate_many_into`), or into the pool's
//! ([`recycle::buffers`]) for the first runs on each thread: a batch maps new memory for its
//! stacked arrays only (and those come from the pool too when a freed batch of the same size
//! left them there). Stacking a list of results in numpy instead cost a fresh, page-faulted
//! recording per run and a second copy of every array.

use std::sync::{Mutex, MutexGuard};

use tvset_core::sim::{RecordBuffers, SimResult};
use tvset_core::{Error, Result};

use crate::recycle;

/// One run's rows of the stacked recording.
struct Slots<'a> {
    t: &'a mut [f64],
    states: &'a mut [f64],
    leader: &'a mut [f64],
    controls: &'a mut [f64],
    modes: &'a mut [u8],
    mode_obstacles: &'a mut [i32],
    formation_error: &'a mut [f64],
}

/// `data` cut into `runs` consecutive slices of `per` elements (`runs` empty ones when `per`
/// is 0).
fn split<T>(data: &mut [T], per: usize, runs: usize) -> Vec<&mut [T]> {
    if per == 0 {
        (0..runs).map(|_| <&mut [T]>::default()).collect()
    } else {
        data.chunks_mut(per).collect()
    }
}

/// `dst = src`, or an error (a bug: the same `q` and number of records give the same lengths,
/// `RecordBuffers::lengths`) rather than a panic on a worker thread.
fn copy<T: Copy>(dst: &mut [T], src: &[T], name: &str) -> Result<()> {
    if dst.len() != src.len() {
        return Err(Error::invalid(name, src.len(), format!("{} elements in the stack (a bug in tvset)", dst.len())));
    }
    dst.copy_from_slice(src);
    Ok(())
}

/// A poisoned lock only means a copy panicked (a bug, reported as such by the batch); the
/// data under it is still whole slices.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The stacked recording of `runs` runs of `q` followers recording `n_records` times each.
pub struct Stack {
    /// Followers per run.
    pub q: usize,
    /// Records per run.
    pub n_records: usize,
    /// One run's lengths of the seven fields ([`RecordBuffers::lengths`]).
    per_run: [usize; 7],
    /// The recording fields of every run, run after run.
    pub data: RecordBuffers,
}

impl Stack {
    /// Zeroed arrays for the stack, from the pool where it has buffers of their sizes; `None`
    /// when their lengths overflow (the memory check before the batch refuses those first).
    pub fn new(runs: usize, q: usize, n_records: usize) -> Option<Stack> {
        let per_run = RecordBuffers::lengths(q, n_records)?;
        let [t, states, leader, controls, modes, obstacles, error] = per_run.map(|per| per.checked_mul(runs));
        let data = RecordBuffers {
            t: recycle::zeroed(t?),
            states: recycle::zeroed(states?),
            leader: recycle::zeroed(leader?),
            controls: recycle::zeroed(controls?),
            modes: recycle::zeroed(modes?),
            mode_obstacles: recycle::zeroed(obstacles?),
            formation_error: recycle::zeroed(error?),
        };
        Some(Stack { q, n_records, per_run, data })
    }

    /// The stack's per-run rows, for the batch to fill ([`Stacker::finish`]).
    pub fn stacker(&mut self, runs: usize) -> Stacker<'_> {
        let (q, n) = (self.q, self.n_records);
        let [t, states, leader, controls, modes, obstacles, error] = self.per_run;
        let d = &mut self.data;
        let mut t = split(&mut d.t, t, runs).into_iter();
        let mut states = split(&mut d.states, states, runs).into_iter();
        let mut leader = split(&mut d.leader, leader, runs).into_iter();
        let mut controls = split(&mut d.controls, controls, runs).into_iter();
        let mut modes = split(&mut d.modes, modes, runs).into_iter();
        let mut mode_obstacles = split(&mut d.mode_obstacles, obstacles, runs).into_iter();
        let mut formation_error = split(&mut d.formation_error, error, runs).into_iter();
        let mut slots = Vec::with_capacity(runs);
        while let (Some(t), Some(s), Some(l), Some(c), Some(m), Some(o), Some(e)) = (
            t.next(),
            states.next(),
            leader.next(),
            controls.next(),
            modes.next(),
            mode_obstacles.next(),
            formation_error.next(),
        ) {
            slots.push(Mutex::new(Slots {
                t,
                states: s,
                leader: l,
                controls: c,
                modes: m,
                mode_obstacles: o,
                formation_error: e,
            }));
        }
        Stacker { q, n_records: n, slots, spare: Mutex::new(Vec::new()) }
    }
}

/// Fills a [`Stack`] from the batch's worker threads.
pub struct Stacker<'a> {
    q: usize,
    n_records: usize,
    slots: Vec<Mutex<Slots<'a>>>,
    /// Buffers of finished runs, for the next ones.
    spare: Mutex<Vec<RecordBuffers>>,
}

impl Stacker<'_> {
    /// The buffers the next run records into: a finished run's, else the pool's.
    pub fn buffers(&self) -> RecordBuffers {
        let spare = lock(&self.spare).pop();
        spare.unwrap_or_else(|| recycle::buffers(self.q, Some(self.n_records as u64)))
    }

    /// Copies run `j`'s recording into its rows and keeps its buffers for the next run; the
    /// result comes back without its recording (the seven recorded vectors empty). A run of
    /// another shape than the stack's (which `tvset.simulate_many` refuses before the batch)
    /// is an error naming it.
    pub fn finish(&self, j: usize, r: Result<SimResult>) -> Result<SimResult> {
        let mut r = r?;
        // (`tvset.simulate_many` and the binding refuse other shapes before the batch.)
        if r.q != self.q || r.t.len() != self.n_records {
            return Err(Error::invalid(
                format!("scenarios[{j}]"),
                format!("a run of {} followers and {} records", r.q, r.t.len()),
                format!("{} and {} as the stack (a bug in tvset)", self.q, self.n_records),
            ));
        }
        let Some(slot) = self.slots.get(j) else {
            return Err(Error::invalid("scenarios", j, "an index of the batch (a bug in tvset)"));
        };
        {
            let mut s = lock(slot);
            copy(&mut *s.t, &r.t, "t")?;
            copy(&mut *s.states, &r.states, "states")?;
            copy(&mut *s.leader, &r.leader, "leader")?;
            copy(&mut *s.controls, &r.controls, "controls")?;
            copy(&mut *s.modes, &r.modes, "modes")?;
            copy(&mut *s.mode_obstacles, &r.mode_obstacles, "mode_obstacles")?;
            copy(&mut *s.formation_error, &r.formation_error, "formation_error")?;
        }
        let buffers = r.take_buffers();
        lock(&self.spare).push(buffers);
        Ok(r)
    }
}

impl Drop for Stacker<'_> {
    /// The finished runs' buffers go to the pool, for the next `simulate` or batch.
    fn drop(&mut self) {
        for b in std::mem::take(&mut *lock(&self.spare)) {
            recycle::give_buffers(b);
        }
    }
}
