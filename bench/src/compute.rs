//! `bench compute`: the per-step compute cost of plant, observer and controller and of their
//! kernels, as percentiles from a tight in-process loop, with the allocations counted.

use crate::alloc_count::allocations;
use crate::error::BenchError;
use crate::stats::{self, Percentiles};
use hdrhistogram::Histogram;
use model::camera;
use observer::FrameInput;
use runtime::clock;
use runtime::scenario::Scenario;
use serde_json::{Value, json};
use std::hint::black_box;
use std::path::Path;

/// One measured step.
pub struct StepCost {
    pub name: &'static str,
    pub hist: Histogram<u64>,
    pub allocations: u64,
}

fn time<F: FnMut()>(name: &'static str, n: usize, mut f: F) -> StepCost {
    let mut hist = stats::histogram();
    for _ in 0..100 {
        f();
    }
    let a0 = allocations();
    for _ in 0..n {
        let t0 = clock::now_ns();
        f();
        let dt = clock::now_ns() - t0;
        hist.saturating_record(dt.max(1));
    }
    StepCost {
        name,
        allocations: allocations() - a0,
        hist,
    }
}

/// Measures every step `n` times from a state 0.5 s into the scenario.
pub fn measure(scenario: &Scenario, n: usize) -> Vec<StepCost> {
    let m = crate::sim::mid_run(scenario, 500);
    let (plant, obs, mut ctrl, ci, cmd, u_c, frame) = (
        m.plant,
        m.observer,
        m.controller,
        m.input,
        m.command,
        m.u_c,
        m.frame,
    );
    let mut out = vec![];
    out.push(time("controller step", n, || {
        black_box(ctrl.on_tick(black_box(&ci)));
    }));
    {
        let mut p = plant.clone();
        out.push(time("plant step (RK4)", n, || {
            black_box(p.advance(black_box(&cmd)));
        }));
    }
    {
        let mut p = plant.clone();
        out.push(time("plant output (FK, camera)", n, || {
            black_box(p.output());
        }));
    }
    if let Some(f) = frame {
        let mut o = obs.clone();
        let features = f.features;
        out.push(time("observer step (propagate + correct)", n, || {
            o.observer.propagate(black_box(&u_c));
            let fi = FrameInput {
                seq: f.seq,
                capture_tick: o.observer.estimate().tick,
                features: &features,
            };
            let _ = black_box(o.observer.correct(&fi));
        }));
    }
    {
        let mut o = obs.clone();
        out.push(time("observer propagate (eq. 17)", n, || {
            o.observer.propagate(black_box(&u_c));
        }));
    }
    if let Some(arm) = &scenario.arm {
        let m = arm.nominal;
        let (q, qd) = (ci.q, ci.qd);
        out.push(time("kernel: FK + J_b + dJ_b", n, || {
            let kin = m
                .kinematics(black_box(&q))
                .unwrap_or_else(|_| unreachable_kin());
            let jb = kin.body_jacobian();
            black_box(kin.body_jacobian_dot(&jb, &qd).ok());
        }));
        let kin = m.kinematics(&q).unwrap_or_else(|_| unreachable_kin());
        out.push(time("kernel: regressor", n, || {
            black_box(kin.regressor(black_box(&qd), &qd, &qd).ok());
        }));
        out.push(time("kernel: CRBA", n, || {
            black_box(black_box(&kin).crba());
        }));
        out.push(time("kernel: forward dynamics", n, || {
            black_box(kin.forward_dynamics(black_box(&qd), &cmd).ok());
        }));
    }
    if let Some(f) = frame {
        let g = obs.observer.estimate().pose;
        out.push(time("kernel: projection + J + pseudo-inverse", n, || {
            let feats = camera::project(&scenario.intrinsics, black_box(&g), &scenario.target);
            black_box(
                camera::measurement(
                    &scenario.intrinsics,
                    &g,
                    &scenario.target,
                    &feats,
                    camera::DEFAULT_CONDITION_LIMIT,
                )
                .ok(),
            );
            black_box(&f);
        }));
    }
    out
}

/// A kinematics failure here would mean the simulated state broke; the scenario validation
/// and the plant's guards rule it out.
fn unreachable_kin() -> ! {
    panic!("the simulated state is finite by construction")
}

pub fn run(scenario: &Scenario, n: usize, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    let costs = measure(scenario, n);
    let mut rows = serde_json::Map::new();
    let mut t = String::from(
        "| step | p50 (µs) | p90 | p99 | p99.9 | max | allocations |\n|---|---|---|---|---|---|---|\n",
    );
    for c in &costs {
        let p = Percentiles::of(&c.hist);
        let mut j = p.json();
        j["allocations"] = json!(c.allocations);
        rows.insert(c.name.to_string(), j);
        let us = |x: u64| format!("{:.2}", x as f64 / 1000.0);
        t += &format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            c.name,
            us(p.p50),
            us(p.p90),
            us(p.p99),
            us(p.p999),
            us(p.max),
            c.allocations
        );
        let file = c.name.replace([' ', ':', '(', ')', '+', '.'], "_");
        stats::write_hgrm(out, &format!("compute_{file}"), &c.hist)?;
    }
    let lines: Vec<(&str, &Histogram<u64>)> =
        costs.iter().take(5).map(|c| (c.name, &c.hist)).collect();
    crate::error::write(
        &out.join("compute.svg"),
        stats::percentile_svg("Per-step compute time", &lines),
    )?;
    let summary = json!({ "benchmark": "compute", "scenario": scenario.spec.name, "iterations": n, "steps": rows });
    stats::write_json(&out.join("compute.json"), &summary)?;
    print!("{t}");
    Ok(summary)
}
