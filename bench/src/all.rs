//! What `bench all` runs, and the project's targets it checks (benchmarks.md states both).

/// The SCHED_FIFO priority of every realtime part.
pub const PRIORITY: u8 = 80;
/// The hop's payloads (bytes), each with every strategy.
pub const HOP_PAYLOADS: [usize; 2] = [64, 16384];
/// The hop's strategies.
pub const HOP_STRATEGIES: [&str; 3] = ["event", "hybrid", "spin"];
/// Rounds of the loop (ours, then the raw chain).
pub const LOOP_ROUNDS: usize = 4;

/// The cyclic wake-up's p99 against cyclictest's p99 from the same run, at most.
pub const WAKEUP_P99_OVER_CYCLICTEST: f64 = 1.1;
/// Each hop's p50 and p99 against raw iceoryx2's with the same strategy, at most.
pub const HOP_OVER_RAW: f64 = 1.2;
/// The loop's round trip against the raw chain plus the steps: p50, at most.
pub const LOOP_P50_OVER_CHAIN: f64 = 1.2;
/// The loop's round trip against the raw chain plus the steps: p99, at most.
pub const LOOP_P99_OVER_CHAIN: f64 = 1.5;
/// The controller step's p99 (µs), at most.
pub const CONTROLLER_STEP_P99_US: f64 = 10.0;
/// The observer step's p99 (µs), at most.
pub const OBSERVER_STEP_P99_US: f64 = 20.0;
/// The plant step's p99 (µs), at most.
pub const PLANT_STEP_P99_US: f64 = 20.0;
