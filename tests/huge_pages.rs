//! A new recording buffer of 4 MiB or more is advised to the kernel for transparent huge pages
//! (`madvise(MADV_HUGEPAGE)`: its first writes fault 2 MiB at a time), a smaller one is not,
//! and the advice changes no result; the same for `zeroed_recording` (a batch's stacked
//! arrays). Checked on Linux through `/proc/self/smaps`: the mapping that holds the buffer
//! carries the `hg` flag (`VM_HUGEPAGE`, set by the advice whatever
//! `/sys/kernel/mm/transparent_hugepage/enabled` says). Skipped where the kernel has no THP
//! (no such directory) or `/proc/self/smaps` shows no flags. One test, so that nothing else
//! in the process maps memory while `/proc/self/smaps` is read.
#![cfg(target_os = "linux")]

use tvset::scenario::Scenario;
use tvset::sim::{simulate, simulate_with_buffers, zeroed_recording, SimOptions};

/// The `VmFlags` of the mapping of `/proc/self/smaps` that contains `addr`.
fn vm_flags(addr: usize) -> Option<Vec<String>> {
    let smaps = std::fs::read_to_string("/proc/self/smaps").ok()?;
    let mut inside = false;
    for line in smaps.lines() {
        let first = line.split_whitespace().next().unwrap_or("");
        if let Some((lo, hi)) = first.split_once('-') {
            if let (Ok(lo), Ok(hi)) = (usize::from_str_radix(lo, 16), usize::from_str_radix(hi, 16)) {
                inside = (lo..hi).contains(&addr);
                continue;
            }
        }
        if inside {
            if let Some(flags) = line.strip_prefix("VmFlags:") {
                return Some(flags.split_whitespace().map(str::to_owned).collect());
            }
        }
    }
    None
}

fn advised(addr: usize, what: &str) -> bool {
    vm_flags(addr).unwrap_or_else(|| panic!("no mapping of {what} in /proc/self/smaps")).iter().any(|f| f == "hg")
}

#[test]
fn large_recordings_are_advised_for_huge_pages() {
    let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap_or_default();
    if !std::path::Path::new("/sys/kernel/mm/transparent_hugepage").exists() || !smaps.contains("VmFlags:") {
        eprintln!("no transparent huge pages in this kernel, or no VmFlags in /proc/self/smaps: skipped");
        return;
    }
    // 400 followers recording 1,001 times: states 400 x 4 x 8 bytes a record, 12.8 MB
    // (advised); the leader's 6 columns, 48 KB (not, though their middle pages would be).
    let s = Scenario::grid(400, 0);
    let opts = SimOptions { t_end: 10.0, dt: 0.01, record_every: 1, ..Default::default() };
    let r = simulate(&s, &opts).unwrap();
    assert_eq!(r.states.len() * 8, 12_812_800);
    // Addresses well inside each buffer (their first page may share a mapping).
    assert!(advised(r.states.as_ptr() as usize + r.states.len() * 4, "the states"), "states not advised");
    assert!(
        !advised(r.leader.as_ptr() as usize + r.leader.len() * 4, "the leader's columns"),
        "a small buffer advised"
    );
    // The same bits as a run recording into buffers that were never advised (a clone's,
    // whose capacity suffices: no new allocation, so no advice) and as a shorter run's rows.
    let again = simulate_with_buffers(&s, &opts, r.clone().into_buffers()).unwrap();
    assert!(format!("{again:?}") == format!("{r:?}"), "results differ");
    let short = simulate(&s, &SimOptions { t_end: 1.0, ..opts }).unwrap();
    let n = short.states.len();
    assert!(short.states.iter().zip(&r.states[..n]).all(|(a, b)| a.to_bits() == b.to_bits()));
    // A batch's stacked arrays: 8 MB of zeros (advised) and 64 KB (not), every value +0.0.
    let big: Vec<f64> = zeroed_recording(1 << 20);
    let small: Vec<f64> = zeroed_recording(8 << 10);
    assert!(big.len() == 1 << 20 && big.iter().all(|v| v.to_bits() == 0));
    assert!(small.len() == 8 << 10 && small.iter().all(|v| v.to_bits() == 0));
    assert!(advised(big.as_ptr() as usize + (4 << 20), "the 8 MB zeros"), "8 MB of zeros not advised");
    assert!(!advised(small.as_ptr() as usize + (32 << 10), "the 64 KB zeros"), "64 KB of zeros advised");
}
