//! The runtime library every process links: the scenario file, the run report and, as the
//! executive grows, the sample contract, clocks, deadline monitoring and iceoryx2 wiring.

pub mod report;
pub mod scenario;
pub mod svg;
