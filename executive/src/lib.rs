//! The supervisor (the `executive` binary's library): it validates a scenario, launches the
//! process set (here or through the link), supervises it, stops it and writes the run's outputs:
//! the run log, the live view, metrics, the report and its plots, and replays a run log.

pub mod check;
pub mod png;
pub mod replay;
pub mod report;
pub mod runlog;
pub mod supervisor;
pub mod svg;
pub mod viewer;
