//! What only the supervisor (the `executive` binary) uses: the policy that decides what a
//! failure leads to, the process table and how processes are started, the run's locks, the
//! recorder that turns the topics into the report in bounded memory, and the report itself.

pub mod agent;
pub mod disk;
pub mod error;
pub mod launch;
pub mod live;
pub mod locks;
pub mod metrics;
pub mod plan;
pub mod policy;
pub mod ports;
pub mod process_loop;
pub mod recorder;
pub mod run;
pub mod summary;
pub mod supervise;
pub mod table;
pub mod watch;

/// Prints to stdout; a closed stdout (`| head`) is not an error of the run.
pub fn say(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().write_all(text.as_bytes());
}
