//! The runtime every process of the set links (plant, observer, controller, vfx-link and the
//! supervisor): the scenario file, the sample contract and its spec, clocks and real-time set-up,
//! the deadline monitor, the iceoryx2 wiring, the process driver and the summaries the processes
//! write, owner-checked paths, and the placement rules. No supervisor and no outputs.

pub mod clock;
pub mod contract;
pub mod cpus;
pub mod driver;
pub mod exit;
pub mod faults;
pub mod ipc;
pub mod link_args;
pub mod monitor;
pub mod owned;
pub mod placement;
pub mod scenario;
pub mod summary;
