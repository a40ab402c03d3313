//! Benchmarks and batch simulation: the in-process closed loop (`sim`), the cyclic wake-up
//! against cyclictest (`jitter`), the IPC hop against raw iceoryx2 (`hop`), the whole process
//! set against a minimal chain of its shape on iceoryx2 (`loop_bench`, `chain`), lockstep's speed
//! (`lockstep`), the observer behind a link against all on one host (`two_hosts`), the fault soak (`soak`), the executive's memory over a long run (`memory`), the per-step compute cost (`compute`), and what they share (`stats`).

pub mod all;
pub mod alloc_count;
pub mod chain;
pub mod compute;
pub mod error;
pub mod hop;
pub mod jitter;
pub mod lockstep;
pub mod loop_bench;
pub mod memory;
pub mod provenance;
pub mod raw;
pub mod sim;
pub mod soak;
pub mod stats;
pub mod two_hosts;
