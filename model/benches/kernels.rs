//! Criterion benchmarks of every per-tick kernel of the model. Run with
//! `cargo bench -p model --bench kernels`; the README's table holds the medians.

use criterion::{Criterion, criterion_group, criterion_main};
use model::camera::{self, Intrinsics, Target};
use model::robot::{JointVector, Model, joint_vector};
use model::se3::{RigidMotion, exp_so3, rot_x};
use nalgebra::Vector3;
use std::hint::black_box;

fn state() -> (Model, JointVector, JointVector, JointVector, JointVector) {
    let m = Model::puma560(RigidMotion::translation(Vector3::new(0.0, 0.0, 0.08)));
    let q = joint_vector([0.1, 0.8, -3.0, 0.2, -0.7, 0.3]);
    let qd = joint_vector([0.3, -0.2, 0.5, 0.1, -0.4, 0.6]);
    let qdr = joint_vector([0.25, -0.1, 0.45, 0.15, -0.35, 0.5]);
    let qddr = joint_vector([1.0, -0.5, 0.7, 2.0, -1.5, 0.4]);
    (m, q, qd, qdr, qddr)
}

fn robot(c: &mut Criterion) {
    let (m, q, qd, qdr, qddr) = state();
    let tau = joint_vector([5.0, 60.0, -10.0, 0.5, 0.2, -0.1]);
    c.bench_function("fk + J_b + dJ_b", |b| {
        b.iter(|| {
            let kin = m.kinematics(black_box(&q)).unwrap();
            let jb = kin.body_jacobian();
            let jd = kin.body_jacobian_dot(&jb, black_box(&qd)).unwrap();
            (jb, jd)
        })
    });
    let kin = m.kinematics(&q).unwrap();
    c.bench_function("fk", |b| {
        b.iter(|| m.kinematics(black_box(&q)).unwrap().camera().p)
    });
    c.bench_function("rnea", |b| {
        b.iter(|| kin.rnea(black_box(&qd), black_box(&qddr)).unwrap())
    });
    c.bench_function("crba", |b| b.iter(|| black_box(&kin).crba()));
    c.bench_function("coriolis matrix", |b| {
        b.iter(|| kin.coriolis_matrix(black_box(&qd)).unwrap())
    });
    c.bench_function("gravity", |b| b.iter(|| black_box(&kin).gravity()));
    c.bench_function("regressor", |b| {
        b.iter(|| {
            kin.regressor(black_box(&qd), black_box(&qdr), black_box(&qddr))
                .unwrap()
        })
    });
    c.bench_function("forward dynamics", |b| {
        b.iter(|| {
            kin.forward_dynamics(black_box(&qd), black_box(&tau))
                .unwrap()
        })
    });
}

/// The 7-joint kernels on the Panda from its URDF (robots/panda.urdf).
fn panda(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");
    let m = model::robot::UrdfRobot::load(
        std::path::Path::new(path),
        "panda_link0",
        "panda_link8",
        RigidMotion::translation(Vector3::new(0.0, 0.0, 0.05)),
    )
    .unwrap()
    .model;
    let q = joint_vector([0.1, -0.5, 0.2, -2.0, 0.3, 1.6, 0.7]);
    let qd = joint_vector([0.3, -0.2, 0.5, 0.1, -0.4, 0.6, 0.2]);
    let qdr = joint_vector([0.25, -0.1, 0.45, 0.15, -0.35, 0.5, 0.1]);
    let qddr = joint_vector([1.0, -0.5, 0.7, 2.0, -1.5, 0.4, 0.3]);
    let tau = joint_vector([5.0, 20.0, -10.0, 0.5, 0.2, -0.1, 0.1]);
    c.bench_function("panda: fk + J_b + dJ_b", |b| {
        b.iter(|| {
            let kin = m.kinematics(black_box(&q)).unwrap();
            let jb = kin.body_jacobian();
            let jd = kin.body_jacobian_dot(&jb, black_box(&qd)).unwrap();
            (jb, jd)
        })
    });
    let kin = m.kinematics(&q).unwrap();
    c.bench_function("panda: rnea", |b| {
        b.iter(|| kin.rnea(black_box(&qd), black_box(&qddr)).unwrap())
    });
    c.bench_function("panda: crba", |b| b.iter(|| black_box(&kin).crba()));
    c.bench_function("panda: regressor", |b| {
        b.iter(|| {
            kin.regressor(black_box(&qd), black_box(&qdr), black_box(&qddr))
                .unwrap()
        })
    });
    c.bench_function("panda: forward dynamics", |b| {
        b.iter(|| {
            kin.forward_dynamics(black_box(&qd), black_box(&tau))
                .unwrap()
        })
    });
    let jb = kin.body_jacobian();
    c.bench_function("panda: J_b pseudo-inverse", |b| {
        b.iter(|| model::robot::jacobian_inverse(black_box(&jb), 7, 1e6).unwrap())
    });
}

fn grid(n: usize) -> Target {
    let side = (n as f64).sqrt().ceil() as usize;
    let pts: Vec<_> = (0..n)
        .map(|i| {
            let (r, c) = (i / side, i % side);
            Vector3::new(
                0.03 * c as f64 - 0.045,
                0.03 * r as f64 - 0.045,
                0.002 * (i % 3) as f64,
            )
        })
        .collect();
    Target::new(&pts).unwrap()
}

fn vision(c: &mut Criterion) {
    let intr = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640.0, 480.0).unwrap();
    let g_true = RigidMotion::new(Vector3::new(0.01, -0.02, 0.5), rot_x(0.1));
    let g_bar = RigidMotion::new(
        g_true.p + Vector3::new(2e-3, -1e-3, 3e-3),
        g_true.r * exp_so3(&Vector3::new(0.01, -0.02, 0.005)),
    );
    for n in [4, 16] {
        let target = grid(n);
        c.bench_function(
            &format!("projection + J + pseudo-inverse, {n} points"),
            |b| {
                b.iter(|| {
                    let f = camera::project(&intr, black_box(&g_true), &target);
                    camera::measurement(
                        &intr,
                        black_box(&g_bar),
                        &target,
                        &f,
                        camera::DEFAULT_CONDITION_LIMIT,
                    )
                    .unwrap()
                })
            },
        );
    }
}

criterion_group!(benches, robot, panda, vision);
criterion_main!(benches);
