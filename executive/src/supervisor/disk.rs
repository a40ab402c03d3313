//! What a run writes to its output folder, estimated before it starts.

use crate::report::{self};
use runtime::scenario::Scenario;

pub fn mb(bytes: u64) -> String {
    format!("{:.1} MB", bytes as f64 / 1e6)
}

/// What a run writes to its output folder, estimated from the sample sizes and the scenario.
#[derive(Clone, Copy, Debug)]
pub struct DiskUse {
    /// The whole run log, and what of it stays on disk (`output.log_keep_files`).
    pub log_total: u64,
    pub log_kept: u64,
    pub csv: u64,
}

/// trajectory.csv, per row (1223 B measured for puma-eye-in-hand, with room).
pub const CSV_ROW_BYTES: u64 = 1300;
/// The report, the plots, the histograms and the summaries.
pub const REPORT_BYTES: u64 = 2 << 20;

impl DiskUse {
    pub fn of(scenario: &Scenario) -> Self {
        let per_tick =
            crate::runlog::bytes_per_tick(scenario.spec.camera.rate_hz, scenario.period_s)
                + crate::viewer::bytes_per_tick(scenario, crate::runlog::MESSAGE_OVERHEAD);
        let log_total = (per_tick * (scenario.ticks + 1) as f64) as u64;
        let out = &scenario.spec.output;
        let file = u64::from(out.log_file_mb) << 20;
        let log_kept = match out.log_keep_files {
            0 => log_total,
            keep => log_total.min(u64::from(keep) * file),
        };
        Self {
            log_total,
            log_kept,
            csv: report::trajectory_rows(scenario) * CSV_ROW_BYTES,
        }
    }

    pub fn needed(&self) -> u64 {
        self.log_kept + self.csv + REPORT_BYTES
    }
}
