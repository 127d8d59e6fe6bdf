//! The paper's controlled cases (the 1 / 4 / 8 % deviations of section 4.1) and the settings
//! every section of `stride reproduce` shares.

use crate::experiments::controlled::FtcOptions;

/// The paper's deviation cases.
pub const CASES: [f64; 3] = [0.01, 0.04, 0.08];
/// Steps per controlled case.
pub const CASE_STEPS: usize = 10;
/// Deviation of the passive divergence run.
pub const PASSIVE_DEVIATION: f64 = 0.001;
/// The foot of the threshold experiment, m (the paper's 30 cm).
pub const THRESHOLD_FOOT: f64 = 0.30;

/// A deviation as a percentage label, e.g. `4 %`.
pub fn pct(p: f64) -> String {
    format!("{} %", (p * 100.0 * 1000.0).round() / 1000.0)
}

pub(crate) fn base_options(methods: crate::experiments::controlled::Methods) -> FtcOptions {
    FtcOptions {
        methods,
        ..FtcOptions::paper_case(0.0, CASE_STEPS)
    }
}
