//! A new recording buffer of 4 MiB or more is advised to the kernel for transparent huge pages
//! (`madvise(MADV_HUGEPAGE)`: its first writes fault 2 MiB at a time), a smaller one is not,
//! and the advice changes no result. Checked on Linux through `/proc/self/smaps`: the mapping
//! that holds the buffer carries the `hg` flag (`VM_HUGEPAGE`, set by the advice whatever
//! `/sys/kernel/mm/transparent_hugepage/enabled` says; a kernel built without THP has no such
//! directory, and the check is skipped there).

use tvset::scenario::Scenario;
use tvset::sim::{simulate, SimOptions};

/// The `VmFlags` of the mapping of `/proc/self/smaps` that contains `addr`.
#[cfg(target_os = "linux")]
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

#[cfg(target_os = "linux")]
#[test]
fn large_recordings_are_advised_for_huge_pages() {
    if !std::path::Path::new("/sys/kernel/mm/transparent_hugepage").exists() {
        eprintln!("no transparent huge pages in this kernel: skipped");
        return;
    }
    // 400 followers recording 1,001 times: states 400 x 4 x 8 bytes a record, 12.8 MB
    // (advised); the leader's 6 columns, 48 KB (not).
    let s = Scenario::grid(400, 0);
    let opts = SimOptions { t_end: 10.0, dt: 0.01, record_every: 1, ..Default::default() };
    let r = simulate(&s, &opts).unwrap();
    assert_eq!(r.states.len() * 8, 12_812_800);
    // An address well inside the states buffer (its first page may share a mapping).
    let inside = r.states.as_ptr() as usize + r.states.len() * 4;
    let flags = vm_flags(inside).expect("the states buffer's mapping in /proc/self/smaps");
    assert!(flags.iter().any(|f| f == "hg"), "states buffer not advised: VmFlags {flags:?}");
    // The leader's columns, 48 KB: their middle pages would be advised too.
    let small = vm_flags(r.leader.as_ptr() as usize + r.leader.len() * 4).expect("the leader buffer's mapping");
    assert!(!small.iter().any(|f| f == "hg"), "a small buffer was advised: VmFlags {small:?}");
    // The same bits as a run recording into buffers that were never advised (a clone's,
    // whose capacity suffices: no new allocation, so no advice) and as a shorter run's rows.
    let again = tvset::sim::simulate_with_buffers(&s, &opts, r.clone().into_buffers()).unwrap();
    assert!(format!("{again:?}") == format!("{r:?}"), "results differ");
    let short = simulate(&s, &SimOptions { t_end: 1.0, ..opts }).unwrap();
    let n = short.states.len();
    assert!(short.states.iter().zip(&r.states[..n]).all(|(a, b)| a.to_bits() == b.to_bits()));
}
