//! The model against Pinocchio: `data/<robot>_pinocchio.json`, written by
//! `scripts/pinocchio_golden.py` — the Puma from an independent build of the same published
//! table, the UR5 and the Panda from the URDFs of PyPI's example-robot-data 6.0.0 (the same
//! bytes as `robots/`, which our loader reads here).

use model::robot::{JointVector, Model, NJ, NP, UrdfRobot};
use model::se3::RigidMotion;
use nalgebra::Matrix4;
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Deserialize)]
struct Golden {
    generator: String,
    pinocchio_version: String,
    robot: String,
    theta: Vec<f64>,
    #[serde(default)]
    urdf: Option<String>,
    #[serde(default)]
    base: String,
    #[serde(default)]
    tip: String,
    #[serde(default)]
    joint_names: Vec<String>,
    #[serde(default)]
    link_mass: Vec<f64>,
    #[serde(default)]
    lower: Vec<f64>,
    #[serde(default)]
    upper: Vec<f64>,
    #[serde(default)]
    effort: Vec<f64>,
    #[serde(default)]
    velocity: Vec<f64>,
    #[serde(default)]
    damping: Vec<f64>,
    #[serde(default)]
    friction: Vec<f64>,
    states: Vec<State>,
}

#[derive(Deserialize)]
#[allow(non_snake_case)]
struct State {
    q: Vec<f64>,
    dq: Vec<f64>,
    ddq: Vec<f64>,
    dq_r: Vec<f64>,
    ddq_r: Vec<f64>,
    tau: Vec<f64>,
    M: Vec<Vec<f64>>,
    C: Vec<Vec<f64>>,
    Jb: Vec<Vec<f64>>,
    dJb: Vec<Vec<f64>>,
    g: Vec<f64>,
    Y_theta: Vec<f64>,
    T_flange: Vec<Vec<f64>>,
}

const ROBOTS: [&str; 3] = ["puma560", "ur5", "panda"];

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

fn rows(m: &[Vec<f64>]) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

/// The top-left `rows × cols` block of `m`, row by row: the arm's part of a padded matrix.
fn block<const R: usize, const C: usize>(
    m: &nalgebra::SMatrix<f64, R, C>,
    rows: usize,
    cols: usize,
) -> Vec<f64> {
    (0..rows)
        .flat_map(|i| (0..cols).map(move |j| m[(i, j)]))
        .collect()
}

fn repo() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

fn load(robot: &str) -> Golden {
    let path = repo().join(format!("model/tests/data/{robot}_pinocchio.json"));
    let text = std::fs::read_to_string(&path).expect("golden file is committed");
    let g: Golden = serde_json::from_str(&text).expect("golden file parses");
    assert_eq!(g.robot, robot);
    g
}

/// The model the generator built, friction off (Pinocchio's RNEA has none): the Puma from its
/// table, the others through our URDF loader from the committed copy of the same file.
fn model(g: &Golden) -> Model {
    let mut m = match &g.urdf {
        None => Model::puma560(RigidMotion::identity()),
        Some(urdf) => loaded(g, urdf).model,
    };
    m.dynamics = m.dynamics.without_friction();
    m
}

fn loaded(g: &Golden, urdf: &str) -> UrdfRobot {
    UrdfRobot::load(&repo().join(urdf), &g.base, &g.tip, RigidMotion::identity())
        .expect("the committed URDF loads")
}

fn v(a: &[f64]) -> JointVector {
    assert!(a.len() <= NJ);
    JointVector::from_fn(|j, _| a.get(j).copied().unwrap_or(0.0))
}

/// All quantities of one state, as (name, ours, Pinocchio's).
fn quantities(m: &Model, s: &State) -> Vec<(&'static str, Vec<f64>, Vec<f64>)> {
    let n = m.dof();
    let kin = m.kinematics(&v(&s.q)).expect("finite q");
    let tau = kin.rnea(&v(&s.dq), &v(&s.ddq)).expect("finite");
    let mass = kin.crba();
    let c = kin.coriolis_matrix(&v(&s.dq)).expect("finite");
    let jb = kin.flange_jacobian();
    let djb = kin.flange_jacobian_dot(&v(&s.dq)).expect("finite");
    let theta = m.dynamics.theta();
    let y = kin
        .regressor(&v(&s.dq), &v(&s.dq_r), &v(&s.ddq_r))
        .expect("finite");
    let t: Matrix4<f64> = kin.flange().to_homogeneous();
    let head = |x: JointVector| x.as_slice()[..n].to_vec();
    vec![
        ("tau", head(tau), s.tau.clone()),
        ("M", block(&mass, n, n), rows(&s.M)),
        ("C", block(&c, n, n), rows(&s.C)),
        ("Jb", block(&jb, 6, n), rows(&s.Jb)),
        ("dJb", block(&djb, 6, n), rows(&s.dJb)),
        ("g", head(kin.gravity()), s.g.clone()),
        ("Y_theta", head(y * theta), s.Y_theta.clone()),
        (
            "slotine_li",
            head(
                kin.slotine_li(&v(&s.dq), &v(&s.dq_r), &v(&s.ddq_r))
                    .expect("finite"),
            ),
            s.Y_theta.clone(),
        ),
        ("T_flange", block(&t, 4, 4), rows(&s.T_flange)),
    ]
}

#[test]
fn golden_files_are_what_the_generator_writes_with_the_pinned_pinocchio() {
    // Each committed file is regenerated here with the generator, Pinocchio 4.1.0 and
    // example-robot-data 6.0.0 (`pip install pin==4.1.0 example-robot-data==6.0.0 numpy`, which
    // .ci/run does) and must be what it writes, number for number: a file edited by hand, or a
    // generator changed without regenerating, fails.
    for robot in ROBOTS {
        let g = load(robot);
        assert_eq!(g.generator, "scripts/pinocchio_golden.py");
        assert_eq!(g.pinocchio_version, "4.1.0", "regenerate with pin==4.1.0");
        assert!(
            g.states.len() >= 50,
            "{robot}: {} states, at least 50 are needed",
            g.states.len()
        );
        let fresh =
            std::env::temp_dir().join(format!("vfx-golden-{robot}-{}.json", std::process::id()));
        let out = std::process::Command::new("python3")
            .arg(repo().join("scripts/pinocchio_golden.py"))
            .arg(robot)
            .arg(&fresh)
            .output()
            .expect("python3 is installed");
        assert!(
            out.status.success(),
            "the generator failed for {robot} (pip install pin==4.1.0 example-robot-data==6.0.0 numpy): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let read = |p: &std::path::Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
        };
        let committed = read(&repo().join(format!("model/tests/data/{robot}_pinocchio.json")));
        let regenerated = read(&fresh);
        let _ = std::fs::remove_file(&fresh);
        assert_eq!(
            regenerated, committed,
            "model/tests/data/{robot}_pinocchio.json is not what scripts/pinocchio_golden.py writes"
        );
    }
}

#[test]
fn the_puma_theta_matches_pinocchio_dynamic_parameters() {
    // Pinocchio's joint frames are ours for the Puma (all axes z); for a URDF arm whose axes
    // are not, θ is in other frames and only its frame-free parts are compared (below).
    let g = load("puma560");
    let theta = model(&g).dynamics.theta();
    assert_eq!(g.theta.len(), 6 * 12);
    agree("theta", 0, &theta.as_slice()[..72], &g.theta).unwrap();
    assert!(theta.as_slice()[72..NP].iter().all(|x| *x == 0.0));
}

/// What the loader read besides the dynamics: names, per-link masses (the Panda's hand and
/// fingers folded into link 7), limits and friction as Pinocchio's URDF parser reads them.
#[test]
fn urdf_arms_load_with_pinocchios_names_masses_limits_and_friction() {
    for robot in ["ur5", "panda"] {
        let g = load(robot);
        let r = loaded(&g, g.urdf.as_deref().unwrap());
        let n = r.model.dof();
        assert_eq!(n, g.joint_names.len(), "{robot}");
        assert_eq!(r.joint_names, g.joint_names, "{robot}");
        let d = &r.model.dynamics;
        let masses: Vec<f64> = d.links[..n].iter().map(|l| l.m).collect();
        agree("link mass", 0, &masses, &g.link_mass).unwrap();
        agree("lower", 0, &r.model.q_min[..n], &g.lower).unwrap();
        agree("upper", 0, &r.model.q_max[..n], &g.upper).unwrap();
        agree("effort", 0, &r.effort_limit[..n], &g.effort).unwrap();
        agree("velocity", 0, &r.velocity_limit[..n], &g.velocity).unwrap();
        agree("damping", 0, &d.viscous[..n], &g.damping).unwrap();
        agree("friction", 0, &d.coulomb_pos[..n], &g.friction).unwrap();
        let neg: Vec<f64> = g.friction.iter().map(|f| -f).collect();
        agree("friction", 0, &d.coulomb_neg[..n], &neg).unwrap();
    }
}

#[test]
fn every_quantity_agrees_with_pinocchio_at_every_state() {
    let mut failures = Vec::new();
    for robot in ROBOTS {
        let g = load(robot);
        let m = model(&g);
        assert_eq!(m.dof(), g.states[0].q.len(), "{robot}");
        for (i, s) in g.states.iter().enumerate() {
            for (name, ours, theirs) in quantities(&m, s) {
                if let Err(e) = agree(name, i, &ours, &theirs) {
                    failures.push(format!("{robot}: {e}"));
                }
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
    for robot in ROBOTS {
        let g = load(robot);
        let m = model(&g);
        for (i, s) in g.states.iter().enumerate() {
            for (name, ours, theirs) in quantities(&m, s) {
                for k in 0..ours.len() {
                    let mut shifted = ours.clone();
                    shifted[k] += 1e-6;
                    assert!(
                        agree(name, i, &shifted, &theirs).is_err(),
                        "{robot} state {i}: {name}[{k}] off by 1e-6 would pass"
                    );
                }
            }
        }
    }
}
