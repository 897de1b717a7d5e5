//! Peak memory of a run that records nothing stays `O(q + m)` (issue 5): a byte-counting
//! global allocator measures the peak heap in use while `Simulation::new` and `run` execute,
//! for formations of 2,000 and 4,000 followers among 600 and 1,200 obstacles
//! ([`Scenario::grid`], `record_every = 0`). Past [`PAIR_LEVELS_AUTO_MAX`] the minimum levels
//! are kept per vehicle, so the peak grows by a bounded number of bytes per follower and per
//! obstacle; a `(q + 1) × m` table alone would add `8·(q + 1)·m` bytes (9.6 to 38.4 MB).
//!
//! A plain `main` (`harness = false` in Cargo.toml): the counter is global, and libtest's own
//! threads would allocate concurrently with a test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use tvset::scenario::Scenario;
use tvset::sim::{SimOptions, Simulation, PAIR_LEVELS_AUTO_MAX};

struct Tracking;

static IN_USE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grow(n: usize) {
    let now = IN_USE.fetch_add(n, Ordering::Relaxed) + n;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: forwards to the system allocator; the counters are relaxed atomics.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // Counted as a new block alongside the old one (the worst case of a move).
        grow(new_size);
        IN_USE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

/// The peak heap (bytes above what was in use before) of building and running `q` followers
/// among `m` obstacles for 0.3 s, recording nothing; and the number of level columns kept.
fn peak(q: usize, m: usize) -> (usize, usize) {
    let model = Scenario::grid(q, m).model().unwrap();
    let opts = SimOptions { t_end: 0.3, dt: 0.01, record_every: 0, ..Default::default() };
    let base = IN_USE.load(Ordering::SeqCst);
    PEAK.store(base, Ordering::SeqCst);
    let r = Simulation::new(&model, &opts).unwrap().run().unwrap();
    let peak = PEAK.load(Ordering::SeqCst) - base;
    assert_eq!(r.t.len(), 0, "nothing recorded");
    (peak, r.metrics.min_level_columns)
}

fn main() {
    let cases = [(2_000, 600), (4_000, 600), (2_000, 1_200), (4_000, 1_200)];
    let mut peaks = Vec::new();
    for &(q, m) in &cases {
        assert!((q + 1) * m > PAIR_LEVELS_AUTO_MAX, "every case is past the per-pair bound");
        let (p, columns) = peak(q, m);
        assert_eq!(columns, 1, "q = {q}, m = {m}: levels kept per vehicle");
        eprintln!("q = {q:>5}, m = {m:>5}: peak {p:>10} bytes (a per-pair table would be {} bytes)", 8 * (q + 1) * m);
        peaks.push(p);
    }
    // Budgets: the per-follower state (packs, supervisors, scratch) and the per-obstacle
    // state (ellipses, broad-phase cells) measured 0.91 KB and 0.28 KB; allow 2 KB each, and 1 MB
    // besides (measured 0.18 MB: the leader's look-ahead ring, the event log).
    const PER_FOLLOWER: usize = 2_048;
    const PER_OBSTACLE: usize = 2_048;
    const FIXED: usize = 1 << 20;
    for (&(q, m), &p) in cases.iter().zip(&peaks) {
        let budget = PER_FOLLOWER * q + PER_OBSTACLE * m + FIXED;
        assert!(p <= budget, "q = {q}, m = {m}: peak {p} bytes over the O(q + m) budget {budget}");
    }
    // Doubling q adds at most the per-follower budget per follower, whatever m; doubling m
    // at most the per-obstacle budget per obstacle (a table would add 8·(q + 1) per obstacle).
    for (a, b, dq, dm) in [(0, 1, 2_000, 0), (2, 3, 2_000, 0), (0, 2, 0, 600), (1, 3, 0, 600)] {
        let d = peaks[b].saturating_sub(peaks[a]);
        let budget = PER_FOLLOWER * dq + PER_OBSTACLE * dm;
        assert!(d <= budget, "cases {a} → {b}: the peak grew by {d} bytes, over {budget}");
    }
    eprintln!("peak_memory: ok");
}
