//! Per-step compute cost of the three nodes on puma-eye-in-hand, from a state mid-run.
//! `cargo bench -p bench --bench steps`.

use criterion::{Criterion, criterion_group, criterion_main};
use observer::FrameInput;
use runtime::scenario::Scenario;
use std::hint::black_box;

fn scenario() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/puma-eye-in-hand.toml"
    );
    Scenario::load(std::path::Path::new(path)).unwrap()
}

fn steps(c: &mut Criterion) {
    let s = scenario();
    // 0.5 s into the run, so every node is mid-manoeuvre.
    let m = bench::sim::mid_run(&s, 500);
    let (plant, obs, mut ctrl, ci, cmd, u_c) =
        (m.plant, m.observer, m.controller, m.input, m.command, m.u_c);
    let Some(frame) = m.frame else { return };

    c.bench_function("controller step (robust law)", |b| {
        b.iter(|| ctrl.on_tick(black_box(&ci)))
    });
    let mut p = plant.clone();
    c.bench_function("plant step (RK4, 1 substep)", |b| {
        b.iter(|| p.advance(black_box(&cmd)))
    });
    let mut p = plant.clone();
    c.bench_function("plant output (FK + camera tick)", |b| b.iter(|| p.output()));
    let o = obs.clone();
    c.bench_function("observer propagate (eq. 17 on the group)", |b| {
        b.iter_batched_ref(
            || o.clone(),
            |o| o.observer.propagate(black_box(&u_c)),
            criterion::BatchSize::SmallInput,
        )
    });
    let fi = FrameInput {
        seq: frame.seq,
        capture_tick: obs.observer.estimate().tick - 1,
        features: &frame.features,
    };
    c.bench_function("observer correct (eq. 23, 5 points)", |b| {
        b.iter_batched_ref(
            || o.clone(),
            |o| o.observer.correct(black_box(&fi)),
            criterion::BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, steps);
criterion_main!(benches);
