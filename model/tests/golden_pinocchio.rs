//! The model against Pinocchio: `data/puma560_pinocchio.json`, written by
//! `scripts/pinocchio_golden.py` from an independent build of the same published table.

use model::robot::{JointVector, Model, NJ, NP};
use model::se3::RigidMotion;
use nalgebra::{Matrix4, Matrix6, SMatrix};
use serde::Deserialize;

#[derive(Deserialize)]
struct Golden {
    generator: String,
    pinocchio_version: String,
    theta: Vec<f64>,
    states: Vec<State>,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct State {
    q: [f64; 6],
    dq: [f64; 6],
    ddq: [f64; 6],
    dq_r: [f64; 6],
    ddq_r: [f64; 6],
    tau: [f64; 6],
    M: [[f64; 6]; 6],
    C: [[f64; 6]; 6],
    Jb: [[f64; 6]; 6],
    dJb: [[f64; 6]; 6],
    g: [f64; 6],
    Y_theta: [f64; 6],
    T_flange: [[f64; 4]; 4],
}

const REL: f64 = 1e-9;
const ABS: f64 = 1e-12;

fn tolerance(reference: f64) -> f64 {
    ABS.max(REL * reference.abs())
}

/// Every entry within 1e-9 relative or 1e-12 absolute; the first that is not is named.
fn agree(what: &str, state: usize, ours: &[f64], reference: &[f64]) -> Result<(), String> {
    assert_eq!(ours.len(), reference.len());
    for (k, (a, b)) in ours.iter().zip(reference).enumerate() {
        if (a - b).abs() > tolerance(*b) || !a.is_finite() {
            return Err(format!(
                "state {state}: {what}[{k}] = {a:.17e}, Pinocchio {b:.17e}"
            ));
        }
    }
    Ok(())
}

fn rows<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

fn row_major<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    (0..R)
        .flat_map(|i| (0..C).map(move |j| m[(i, j)]))
        .collect()
}

fn load() -> Golden {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/puma560_pinocchio.json"
    ))
    .expect("golden file is committed");
    serde_json::from_str(&text).expect("golden file parses")
}

/// The published model, friction off, as the generator builds it.
fn model() -> Model {
    let mut m = Model::puma560(RigidMotion::identity());
    m.dynamics = m.dynamics.without_friction();
    m
}

fn v(a: &[f64; 6]) -> JointVector {
    JointVector::from_column_slice(a)
}

/// All quantities of one state, as (name, ours, Pinocchio's).
fn quantities(m: &Model, s: &State) -> Vec<(&'static str, Vec<f64>, Vec<f64>)> {
    let kin = m.kinematics(&v(&s.q)).expect("finite q");
    let tau = kin.rnea(&v(&s.dq), &v(&s.ddq)).expect("finite");
    let mass: Matrix6<f64> = kin.crba();
    let c = kin.coriolis_matrix(&v(&s.dq)).expect("finite");
    let jb = kin.flange_jacobian();
    let djb = kin.flange_jacobian_dot(&v(&s.dq)).expect("finite");
    let theta = m.dynamics.theta();
    let y = kin
        .regressor(&v(&s.dq), &v(&s.dq_r), &v(&s.ddq_r))
        .expect("finite");
    let t: Matrix4<f64> = kin.flange().to_homogeneous();
    vec![
        ("tau", tau.as_slice().to_vec(), s.tau.to_vec()),
        ("M", row_major(&mass), rows(&s.M)),
        ("C", row_major(&c), rows(&s.C)),
        ("Jb", row_major(&jb), rows(&s.Jb)),
        ("dJb", row_major(&djb), rows(&s.dJb)),
        ("g", kin.gravity().as_slice().to_vec(), s.g.to_vec()),
        (
            "Y_theta",
            (y * theta).as_slice().to_vec(),
            s.Y_theta.to_vec(),
        ),
        (
            "slotine_li",
            kin.slotine_li(&v(&s.dq), &v(&s.dq_r), &v(&s.ddq_r))
                .expect("finite")
                .as_slice()
                .to_vec(),
            s.Y_theta.to_vec(),
        ),
        ("T_flange", row_major(&t), rows(&s.T_flange)),
    ]
}

#[test]
fn golden_file_is_what_the_generator_writes_with_the_pinned_pinocchio() {
    // The committed file is regenerated here with the generator and Pinocchio 4.1.0
    // (`pip install pin==4.1.0 numpy`, which .ci/run does) and must be what it writes, number
    // for number: a file edited by hand, or a generator changed without regenerating, fails.
    let g = load();
    assert_eq!(g.generator, "scripts/pinocchio_golden.py");
    assert_eq!(g.pinocchio_version, "4.1.0", "regenerate with pin==4.1.0");
    assert!(
        g.states.len() >= 50,
        "{} states, at least 50 are needed",
        g.states.len()
    );
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let fresh = std::env::temp_dir().join(format!("vfx-golden-{}.json", std::process::id()));
    let out = std::process::Command::new("python3")
        .arg(format!("{root}/scripts/pinocchio_golden.py"))
        .arg(&fresh)
        .output()
        .expect("python3 is installed");
    assert!(
        out.status.success(),
        "the generator failed (is `pin==4.1.0` installed? pip install pin==4.1.0 numpy): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    };
    let committed = read(std::path::Path::new(&format!(
        "{root}/model/tests/data/puma560_pinocchio.json"
    )));
    let regenerated = read(&fresh);
    let _ = std::fs::remove_file(&fresh);
    assert_eq!(
        regenerated, committed,
        "model/tests/data/puma560_pinocchio.json is not what scripts/pinocchio_golden.py writes"
    );
}

#[test]
fn theta_matches_pinocchio_dynamic_parameters() {
    let g = load();
    let theta = model().dynamics.theta();
    assert_eq!(g.theta.len(), NP);
    agree("theta", 0, theta.as_slice(), &g.theta).unwrap();
}

#[test]
fn every_quantity_agrees_with_pinocchio_at_every_state() {
    let g = load();
    let m = model();
    let mut failures = Vec::new();
    for (i, s) in g.states.iter().enumerate() {
        for (name, ours, theirs) in quantities(&m, s) {
            if let Err(e) = agree(name, i, &ours, &theirs) {
                failures.push(e);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} disagreements:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// The comparison is tight enough that any one quantity off by 1e-6 fails it: no reference
/// value is so large that 1e-6 falls within its relative tolerance, and a shifted entry is
/// caught wherever it sits.
#[test]
fn an_error_of_1e_6_in_any_entry_would_be_caught() {
    let g = load();
    let m = model();
    for (i, s) in g.states.iter().enumerate() {
        for (name, ours, theirs) in quantities(&m, s) {
            for k in 0..ours.len() {
                let mut shifted = ours.clone();
                shifted[k] += 1e-6;
                assert!(
                    agree(name, i, &shifted, &theirs).is_err(),
                    "state {i}: {name}[{k}] off by 1e-6 would pass"
                );
            }
        }
    }
    let _ = NJ;
}
