//! The runtime library every process links: the scenario file, the sample contract, clocks
//! and real-time set-up, the deadline monitor, the iceoryx2 wiring, and the run report.

pub mod clock;
pub mod contract;
pub mod ipc;
pub mod monitor;
pub mod node;
pub mod node_summary;
pub mod owned;
pub mod png;
pub mod replay;
pub mod report;
pub mod runlog;
pub mod scenario;
pub mod supervisor;
pub mod svg;
pub mod viewer;
