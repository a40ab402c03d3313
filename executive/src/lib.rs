//! The runtime library every process links: the scenario file and, as the executive grows,
//! the sample contract, clocks, deadline monitoring and iceoryx2 wiring.

pub mod scenario;
