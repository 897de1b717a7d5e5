//! Batch runs: many scenarios (Monte Carlo over initial states, gains, obstacles) on all cores.
//!
//! Each scenario runs sequentially inside ([`SimOptions::parallel`] is ignored); the scenarios
//! are spread over rayon's threads. Results come back in the order of the scenarios, and each
//! is exactly what [`simulate`] returns for that scenario alone: a failing scenario yields its
//! error in its slot and does not stop the others.
//!
//! ```
//! use tvset_core::batch::simulate_many;
//! use tvset_core::scenario::Scenario;
//! use tvset_core::sim::{simulate, SimOptions};
//!
//! let scenarios: Vec<Scenario> = (0..4)
//!     .map(|k| {
//!         let mut s = Scenario::paper();
//!         s.followers[0].initial_state[0] -= k as f64;
//!         s
//!     })
//!     .collect();
//! let opts = SimOptions { t_end: 5.0, record_every: 10, ..Default::default() };
//! let results = simulate_many(&scenarios, &opts, None);
//! assert_eq!(results.len(), 4);
//! assert_eq!(results[2].as_ref().unwrap(), &simulate(&scenarios[2], &opts)?);
//! # Ok::<(), tvset_core::Error>(())
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use crate::error::Result;
use crate::scenario::Scenario;
use crate::sim::{simulate, simulate_with_buffers, RecordBuffers, SimOptions, SimResult};

/// A progress callback: `(done, total)`, called once per finished scenario, with `done`
/// strictly increasing (calls are serialised), from whichever thread finished it.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// Runs every scenario with `options` on `threads` threads (`None`: rayon's global pool, one
/// thread per core; `Some(1)`: on the calling thread), each scenario sequential inside.
/// Results are in the order of `scenarios`.
pub fn simulate_many(scenarios: &[Scenario], options: &SimOptions, threads: Option<usize>) -> Vec<Result<SimResult>> {
    simulate_many_with_progress(scenarios, options, threads, None)
}

/// [`simulate_many`] with an optional progress callback (see [`Progress`]).
pub fn simulate_many_with_progress(
    scenarios: &[Scenario],
    options: &SimOptions,
    threads: Option<usize>,
    progress: Option<Progress<'_>>,
) -> Vec<Result<SimResult>> {
    let opts = SimOptions { parallel: false, ..*options };
    let counter = Counter::new(scenarios.len(), progress);
    run_all(scenarios, threads, &|_, s: &Scenario| {
        let r = simulate(s, &opts);
        counter.finished();
        r
    })
}

/// What [`simulate_many_with`] reports to, and hears from, its caller while it runs.
#[derive(Clone, Copy, Default)]
pub struct BatchHooks<'a> {
    /// Called after each finished scenario (see [`Progress`]).
    pub progress: Option<Progress<'a>>,
    /// Cancellation: once another thread sets it, the scenarios not yet started are skipped
    /// (those running finish).
    pub cancel: Option<&'a AtomicBool>,
}

/// [`simulate_many`] with [`BatchHooks`]: progress reports and cancellation. A scenario skipped
/// because `cancel` was set before it started has `None` in its slot; every other slot is
/// exactly what [`simulate`] returns for that scenario.
///
/// ```
/// use std::sync::atomic::AtomicBool;
/// use tvset_core::batch::{simulate_many_with, BatchHooks};
/// use tvset_core::scenario::Scenario;
/// use tvset_core::sim::SimOptions;
///
/// let scenarios = vec![Scenario::paper(); 3];
/// let opts = SimOptions { t_end: 1.0, ..Default::default() };
/// let cancel = AtomicBool::new(true); // cancelled before the start: nothing runs
/// let out = simulate_many_with(&scenarios, &opts, Some(1), BatchHooks { cancel: Some(&cancel), ..Default::default() });
/// assert!(out.iter().all(Option::is_none));
/// ```
pub fn simulate_many_with(
    scenarios: &[Scenario],
    options: &SimOptions,
    threads: Option<usize>,
    hooks: BatchHooks<'_>,
) -> Vec<Option<Result<SimResult>>> {
    simulate_many_into(scenarios, options, threads, hooks, &|_| RecordBuffers::default(), &|_, r| r)
}

/// [`simulate_many_with`], where run `i` records into the buffers `buffers(i)` gives
/// ([`simulate_with_buffers`]: the same result, bit for bit, whatever they held) and its
/// outcome goes to `finish(i, outcome)` on the thread that ran it; slot `i` holds what `finish`
/// returned (`None`: skipped, as for [`simulate_many_with`]). Progress is reported once
/// `finish` has returned.
///
/// A batch that keeps only what `finish` extracts can hand each result's buffers
/// ([`SimResult::into_buffers`]) to the next run, so that its recording reuses memory that is
/// already mapped rather than page-faulting a fresh allocation:
///
/// ```
/// use std::sync::Mutex;
/// use tvset_core::batch::{simulate_many_into, BatchHooks};
/// use tvset_core::scenario::Scenario;
/// use tvset_core::sim::{simulate, RecordBuffers, SimOptions};
///
/// let scenarios = vec![Scenario::paper(); 4];
/// let opts = SimOptions { t_end: 2.0, ..Default::default() };
/// let spare: Mutex<Vec<RecordBuffers>> = Mutex::new(Vec::new());
/// let take = |_: usize| spare.lock().unwrap().pop().unwrap_or_default();
/// // Keep each run's final formation error, and its buffers for the next run.
/// let keep = |_: usize, r: tvset_core::Result<_>| {
///     let r: tvset_core::sim::SimResult = r?;
///     let error = r.metrics.final_formation_error;
///     spare.lock().unwrap().push(r.into_buffers());
///     Ok::<f64, tvset_core::Error>(error)
/// };
/// let out = simulate_many_into(&scenarios, &opts, Some(1), BatchHooks::default(), &take, &keep);
/// let alone = simulate(&scenarios[0], &opts)?.metrics.final_formation_error;
/// assert!(out.iter().all(|e| e.as_ref().unwrap().as_ref().unwrap().to_bits() == alone.to_bits()));
/// # Ok::<(), tvset_core::Error>(())
/// ```
pub fn simulate_many_into<T: Send>(
    scenarios: &[Scenario],
    options: &SimOptions,
    threads: Option<usize>,
    hooks: BatchHooks<'_>,
    buffers: &(dyn Fn(usize) -> RecordBuffers + Sync),
    finish: &(dyn Fn(usize, Result<SimResult>) -> T + Sync),
) -> Vec<Option<T>> {
    let opts = SimOptions { parallel: false, ..*options };
    let counter = Counter::new(scenarios.len(), hooks.progress);
    run_all(scenarios, threads, &|i: usize, s: &Scenario| {
        if hooks.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return None;
        }
        let out = finish(i, simulate_with_buffers(s, &opts, buffers(i)));
        counter.finished();
        Some(out)
    })
}

/// Counts finished scenarios and reports them to a [`Progress`] callback, one call at a time.
struct Counter<'a> {
    done: Mutex<usize>,
    total: usize,
    progress: Option<Progress<'a>>,
}

impl<'a> Counter<'a> {
    fn new(total: usize, progress: Option<Progress<'a>>) -> Self {
        Counter { done: Mutex::new(0), total, progress }
    }

    fn finished(&self) {
        if let Some(cb) = self.progress {
            // A poisoned lock only means another callback panicked; keep counting.
            let mut d = self.done.lock().unwrap_or_else(|e| e.into_inner());
            *d += 1;
            cb(*d, self.total);
        }
    }
}

#[cfg(feature = "parallel")]
fn run_all<T: Send>(
    scenarios: &[Scenario],
    threads: Option<usize>,
    one: &(dyn Fn(usize, &Scenario) -> T + Sync),
) -> Vec<T> {
    use rayon::prelude::*;
    let par = || scenarios.par_iter().with_max_len(1).enumerate().map(|(i, s)| one(i, s)).collect::<Vec<_>>();
    match threads {
        Some(n) if n <= 1 || scenarios.len() <= 1 => scenarios.iter().enumerate().map(|(i, s)| one(i, s)).collect(),
        Some(n) => match rayon::ThreadPoolBuilder::new().num_threads(n).build() {
            Ok(pool) => pool.install(par),
            // No threads to be had: run on the global pool instead.
            Err(_) => par(),
        },
        None => par(),
    }
}

#[cfg(not(feature = "parallel"))]
fn run_all<T: Send>(
    scenarios: &[Scenario],
    _threads: Option<usize>,
    one: &(dyn Fn(usize, &Scenario) -> T + Sync),
) -> Vec<T> {
    scenarios.iter().enumerate().map(|(i, s)| one(i, s)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    /// Variations of the paper preset: initial states, gains, an extra obstacle, and one
    /// scenario that fails (a follower starts inside an obstacle).
    fn scenarios() -> Vec<Scenario> {
        let mut v = Vec::new();
        for k in 0..7 {
            let mut s = Scenario::paper();
            s.followers[0].initial_state[0] -= 0.5 * k as f64;
            s.followers[1].initial_state[3] += 0.2 * k as f64;
            s.controller.gamma = 0.1 + 0.05 * k as f64;
            s.controller.c0 = 0.2 + 0.1 * k as f64;
            v.push(s);
        }
        let mut bad = Scenario::paper();
        bad.followers[0].initial_state[..2].copy_from_slice(&bad.obstacles[0].center);
        v.insert(3, bad);
        v
    }

    #[test]
    fn cancelling_skips_the_scenarios_not_started() {
        let scenarios = scenarios();
        let opts = SimOptions { t_end: 5.0, dt: 0.01, record_every: 5, ..Default::default() };
        let single: Vec<_> = scenarios.iter().map(|s| simulate(s, &opts)).collect();
        for threads in [Some(1), Some(2), None] {
            // Cancel from the progress callback once three scenarios have finished: on one
            // thread exactly the first three ran; on more, at most one more per thread.
            let cancel = AtomicBool::new(false);
            let cb = |done: usize, _total: usize| {
                if done == 3 {
                    cancel.store(true, Ordering::SeqCst);
                }
            };
            let hooks = BatchHooks { progress: Some(&cb), cancel: Some(&cancel) };
            let out = simulate_many_with(&scenarios, &opts, threads, hooks);
            assert_eq!(out.len(), scenarios.len());
            let ran = out.iter().filter(|r| r.is_some()).count();
            if threads == Some(1) {
                assert_eq!(ran, 3);
                assert!(out[3..].iter().all(Option::is_none));
            } else if threads == Some(2) {
                assert!((3..=5).contains(&ran), "{ran}");
            } else {
                assert!(ran >= 3, "{ran}");
            }
            for (k, r) in out.iter().enumerate() {
                match (r, &single[k]) {
                    (None, _) => {}
                    (Some(Ok(a)), Ok(b)) => assert!(a == b, "scenario {k}"),
                    (Some(Err(a)), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    _ => panic!("scenario {k}: one failed, the other did not"),
                }
            }
        }
        let none = simulate_many_with(&scenarios, &opts, Some(2), BatchHooks::default());
        assert!(none.iter().all(Option::is_some));
    }

    /// `simulate_many_into`: each slot is `finish` of its own scenario's run (the index it is
    /// given is the scenario's), equal to `simulate` alone by `==` on every field, whatever
    /// buffers the runs record into: buffers passed from run to run across threads, and
    /// buffers of the wrong sizes filled with garbage.
    #[test]
    fn simulate_many_into_records_into_given_buffers_with_the_same_results() {
        let scenarios = scenarios();
        let opts = SimOptions { t_end: 6.0, dt: 0.01, record_every: 3, ..Default::default() };
        let single: Vec<_> = scenarios.iter().map(|s| simulate(s, &opts)).collect();
        let garbage = |k: usize| RecordBuffers {
            t: vec![f64::NAN; 7 * k + 1],
            states: vec![-3.5; 100 * k],
            leader: vec![1e300; 5],
            controls: vec![f64::INFINITY; 3000],
            modes: vec![7; 11 * k],
            mode_obstacles: vec![-9; 40],
            formation_error: vec![2.0; k],
        };
        for threads in [Some(1), Some(2), None] {
            let spare: Mutex<Vec<RecordBuffers>> = Mutex::new((0..3).map(garbage).collect());
            let taken = AtomicUsize::new(0);
            let take = |_: usize| {
                taken.fetch_add(1, Ordering::SeqCst);
                spare.lock().unwrap().pop().unwrap_or_else(|| garbage(5))
            };
            let keep = |i: usize, r: Result<SimResult>| {
                let out = r.map(|r| {
                    let copy = r.clone();
                    spare.lock().unwrap().push(r.into_buffers());
                    copy
                });
                (i, out)
            };
            let out = simulate_many_into(&scenarios, &opts, threads, BatchHooks::default(), &take, &keep);
            assert_eq!(taken.load(Ordering::SeqCst), scenarios.len());
            for (k, slot) in out.into_iter().enumerate() {
                let (i, r) = slot.expect("no cancellation");
                assert_eq!(i, k, "finish is given its scenario's index");
                match (r, &single[k]) {
                    (Ok(a), Ok(b)) => assert!(&a == b, "scenario {k}, threads {threads:?}: results differ"),
                    (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    _ => panic!("scenario {k}: one failed, the other did not"),
                }
            }
        }
    }

    /// Run `i` records into the very buffers `buffers(i)` gave (large enough, filled with
    /// garbage): each slot's recording is at the address handed out for its index.
    #[test]
    fn simulate_many_into_records_into_the_buffers_given_for_each_index() {
        let scenarios = scenarios();
        let opts = SimOptions { t_end: 1.0, dt: 0.01, record_every: 1, ..Default::default() };
        for threads in [Some(1), Some(2)] {
            let given = Mutex::new(vec![0usize; scenarios.len()]);
            let take = |i: usize| {
                let b = RecordBuffers {
                    t: vec![f64::NAN; 2000],
                    states: vec![f64::NAN; 2000],
                    leader: vec![f64::NAN; 2000],
                    controls: vec![f64::NAN; 2000],
                    modes: vec![9; 2000],
                    mode_obstacles: vec![-9; 2000],
                    formation_error: vec![f64::NAN; 2000],
                };
                given.lock().unwrap()[i] = b.states.as_ptr() as usize;
                b
            };
            let keep = |_: usize, r: Result<SimResult>| r.map(|r| (r.states.as_ptr() as usize, r));
            let out = simulate_many_into(&scenarios, &opts, threads, BatchHooks::default(), &take, &keep);
            let given = given.into_inner().unwrap();
            for (k, slot) in out.into_iter().enumerate() {
                match slot.expect("no cancellation") {
                    Ok((at, r)) => {
                        assert_eq!(at, given[k], "scenario {k}: not recorded into its buffers");
                        assert!(r == simulate(&scenarios[k], &opts).unwrap(), "scenario {k}");
                    }
                    Err(_) => assert!(simulate(&scenarios[k], &opts).is_err()),
                }
            }
        }
    }

    #[test]
    fn simulate_many_equals_individual_runs_in_order() {
        let scenarios = scenarios();
        let opts = SimOptions { t_end: 20.0, dt: 0.01, record_every: 5, ..Default::default() };
        let single: Vec<_> = scenarios.iter().map(|s| simulate(s, &opts)).collect();
        for threads in [None, Some(1), Some(2), Some(3)] {
            let calls = AtomicUsize::new(0);
            let last = AtomicUsize::new(0);
            let cb = |done: usize, total: usize| {
                assert_eq!(total, scenarios.len());
                assert!(done > last.swap(done, Ordering::SeqCst), "done must increase");
                calls.fetch_add(1, Ordering::SeqCst);
            };
            let many = simulate_many_with_progress(&scenarios, &opts, threads, Some(&cb));
            assert_eq!(calls.load(Ordering::SeqCst), scenarios.len());
            assert_eq!(many.len(), single.len());
            for (k, (a, b)) in many.iter().zip(&single).enumerate() {
                match (a, b) {
                    (Ok(a), Ok(b)) => assert!(a == b, "scenario {k}, threads {threads:?}: results differ"),
                    (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                    _ => panic!("scenario {k}, threads {threads:?}: one failed, the other did not"),
                }
            }
            assert!(many[3].is_err(), "the scenario starting inside an obstacle fails in its own slot");
        }
        // `parallel` in the options changes nothing.
        let par = simulate_many(&scenarios[..2], &SimOptions { parallel: true, ..opts }, None);
        assert!(par[1].as_ref().unwrap() == single[1].as_ref().unwrap());
        assert!(simulate_many(&[], &opts, None).is_empty());
    }
}
