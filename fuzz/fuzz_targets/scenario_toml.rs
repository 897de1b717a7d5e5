//! Scenario files as TOML: parse → validate → a short bounded simulation.
//!
//! Property ([`tvset_fuzz::check_scenario_text`]): never a panic or a hang; an error names its
//! field; a scenario that parses is finite, builds, round-trips through JSON, and simulates to
//! an error or to finite numbers only.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        tvset_fuzz::check_scenario_text(text, true);
    }
});
