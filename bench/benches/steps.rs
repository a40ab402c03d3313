//! Per-step compute cost of the three nodes on puma-eye-in-hand, from a state mid-run.
//! `cargo bench -p bench --bench steps`.

use controller::{ControllerInput, ControllerNode};
use criterion::{Criterion, criterion_group, criterion_main};
use executive::scenario::Scenario;
use observer::{FrameInput, ObserverNode};
use plant::PlantNode;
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
    // Run 0.5 s so every node is mid-manoeuvre.
    let mut plant = PlantNode::from_scenario(&s);
    let mut obs = ObserverNode::from_scenario(&s);
    let ctrl = ControllerNode::from_scenario(&s);
    let mut u_c = nalgebra::Vector6::zeros();
    let mut last_frame = None;
    let mut input = None;
    for k in 0..500 {
        let (out, frame) = plant.output();
        if let Some(f) = frame {
            last_frame = Some(f);
        }
        let fi = frame.as_ref().map(|f| FrameInput {
            seq: f.seq,
            capture_tick: f.capture_tick,
            features: &f.features,
        });
        let (est, _) = obs.on_tick(k, &out.q, &out.qd, &u_c, fi.as_slice());
        let ci = ControllerInput {
            q: out.q,
            qd: out.qd,
            estimate: est.pose,
            u_e: est.u_e,
        };
        let (cmd, tel) = ctrl.on_tick(&ci);
        u_c = tel.u_c;
        input = Some((ci, cmd));
        plant.advance(&cmd);
    }
    let (ci, cmd) = input.unwrap();
    let frame = last_frame.unwrap();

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
