//! An arm the 1 kHz loop cannot integrate or hold is refused before anything runs, with the
//! key, the number, the bound and the fix (runtime::scenario::stability). Each case is a shipped
//! robot's URDF with one edit a user could make, in a scenario of this test's own.

use runtime::scenario::Scenario;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A folder of this test's own, made fresh.
fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("arm_stability_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `scenario` with its URDF replaced by `robot` (edited by `edit_urdf`) and its text by
/// `edit_toml`, loaded from a folder of its own.
fn load(
    name: &str,
    scenario: &str,
    robot: &str,
    edit_urdf: impl Fn(String) -> String,
    edit_toml: impl Fn(String) -> String,
) -> Result<Scenario, String> {
    let d = dir(name);
    let urdf = std::fs::read_to_string(root().join("robots").join(robot)).unwrap();
    std::fs::write(d.join(robot), edit_urdf(urdf)).unwrap();
    let text = std::fs::read_to_string(root().join("scenarios").join(scenario)).unwrap();
    let text = text.replace(&format!("../robots/{robot}"), robot);
    std::fs::write(d.join(scenario), edit_toml(text)).unwrap();
    Scenario::load(&d.join(scenario)).map_err(|e| e.to_string())
}

/// The element `<tag name="name" ...>...</tag>` of `urdf` with `f` applied to it.
fn in_element(urdf: &str, tag: &str, name: &str, f: impl Fn(&str) -> String) -> String {
    let at = urdf
        .find(&format!("<{tag} name=\"{name}\""))
        .unwrap_or_else(|| panic!("no {tag} {name}"));
    let end = at + urdf[at..].find(&format!("</{tag}>")).unwrap();
    format!("{}{}{}", &urdf[..at], f(&urdf[at..end]), &urdf[end..])
}

#[test]
fn the_shipped_arms_pass() {
    for name in [
        "puma-eye-in-hand",
        "paper-ideal",
        "puma-heavy-payload",
        "ur5-eye-in-hand",
        "ur5-ideal",
        "panda-eye-in-hand",
        "panda-ideal",
    ] {
        let path = root().join(format!("scenarios/{name}.toml"));
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let arm = s.arm.as_ref().unwrap();
        let st = runtime::scenario::stability::of(arm, s.period_s, 1).unwrap();
        assert!(
            st.rk4_step < 2.785 && st.track_radius < 1.0 && st.hold_radius < 1.0,
            "{name}: {st:?}"
        );
    }
}

/// A heavily damped wrist (the Panda's joint 7 with 200 N m s/rad): explicit RK4 at 1 ms blows
/// up on it. Refused naming `plant.substeps`, the joint and the substeps that make it stable;
/// with those substeps the same arm is accepted.
#[test]
fn a_damping_rk4_cannot_integrate_is_refused_with_the_substeps_that_can() {
    let damped = |u: String| {
        in_element(&u, "joint", "panda_joint7", |j| {
            j.replace("damping=\"0.003\"", "damping=\"200\"")
        })
    };
    let e = load(
        "damped",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        damped,
        |t| t,
    )
    .unwrap_err();
    assert!(
        e.contains("plant.substeps") && e.contains("panda_joint7"),
        "{e}"
    );
    assert!(e.contains("above RK4's bound 2.785"), "{e}");
    let needed: u32 = e
        .split("substeps = ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no substeps in: {e}"));
    assert!(needed > 1, "{e}");
    let with = |t: String| t.replace("substeps = 1 ", &format!("substeps = {needed} "));
    let s = load(
        "damped_substeps",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        damped,
        with,
    );
    assert!(s.is_ok(), "with substeps = {needed}: {:?}", s.err());
    let fewer = |t: String| t.replace("substeps = 1 ", &format!("substeps = {} ", needed - 1));
    let s = load(
        "damped_fewer",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        damped,
        fewer,
    );
    assert!(s.is_err(), "substeps = {} is still unstable", needed - 1);
}

/// `plant.substeps = "auto"` on the same damped wrist: the fewest substeps that keep the
/// fastest damping mode's λ·h/substeps at or below half of RK4's bound, computed here from the
/// mode's rate; one fewer would not.
#[test]
fn auto_substeps_are_the_fewest_within_half_the_rk4_bound() {
    use runtime::scenario::stability::{AUTO_STEP, RK4_REAL_BOUND, of};
    assert_eq!(AUTO_STEP, RK4_REAL_BOUND / 2.0);
    let damped = |u: String| {
        in_element(&u, "joint", "panda_joint7", |j| {
            j.replace("damping=\"0.003\"", "damping=\"200\"")
        })
    };
    let auto = |t: String| t.replace("substeps = 1 ", "substeps = \"auto\" ");
    let s = load(
        "damped_auto",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        damped,
        auto,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let arm = s.arm.as_ref().unwrap();
    let rate = of(arm, s.period_s, 1).unwrap().damping_rate;
    let n = s.substeps;
    assert!(n > 1, "{n} substeps for a mode of {rate} 1/s");
    assert!(rate * s.period_s / f64::from(n) <= AUTO_STEP, "{n}: {rate}");
    assert!(
        rate * s.period_s / f64::from(n - 1) > AUTO_STEP,
        "{} would do",
        n - 1
    );
    // The shipped Panda's wrist needs one.
    let undamped = load("auto", "panda-eye-in-hand.toml", "panda.urdf", |u| u, auto).unwrap();
    assert_eq!(undamped.substeps, 1);
    // A word other than "auto" is refused naming the key.
    let e = load(
        "fast",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        |u| u,
        |t| t.replace("substeps = 1 ", "substeps = \"fast\" "),
    )
    .unwrap_err();
    assert!(
        e.contains("plant.substeps") && e.contains("\"auto\""),
        "{e}"
    );
}

/// Torque limits too small to hold the initial posture against gravity: refused naming the
/// joint's `plant.torque_limit_nm` entry and the torque it needs, computed here with the true
/// robot's RNEA at q0; a limit just above that is accepted.
#[test]
fn a_torque_limit_that_cannot_hold_the_initial_posture_is_refused() {
    let path = root().join("scenarios/ur5-eye-in-hand.toml");
    let s = Scenario::load(&path).unwrap();
    let arm = s.arm.as_ref().unwrap();
    let g = arm.truth.kinematics(&arm.q0).unwrap().gravity();
    let j = (0..6)
        .max_by(|&a, &b| g[a].abs().total_cmp(&g[b].abs()))
        .unwrap();
    let need = g[j].abs();
    assert!(need > 1.0, "joint {j} needs only {need} N m");
    let with_limit = |limit: f64| {
        let mut limits = arm.torque_limit.as_slice()[..6].to_vec();
        limits[j] = limit;
        let list: Vec<String> = limits.iter().map(|l| format!("{l:?}")).collect();
        let text = std::fs::read_to_string(&path).unwrap();
        let text = text.replace(
            "[plant]\n",
            &format!("[plant]\ntorque_limit_nm = [{}]\n", list.join(", ")),
        );
        let d = dir(&format!("gravity_{limit}"));
        let text = text.replace("\"../robots/", &format!("\"{}/robots/", root().display()));
        std::fs::write(d.join("s.toml"), text).unwrap();
        Scenario::load(&d.join("s.toml")).map_err(|e| e.to_string())
    };
    let e = with_limit(0.9 * need).unwrap_err();
    assert!(
        e.contains(&format!("plant.torque_limit_nm[{j}]"))
            && e.contains(&format!("needs {need:.2} N m")),
        "{e}"
    );
    assert!(with_limit(1.1 * need).is_ok());
}

/// K_ξ far beyond what a torque held over 1 ms can hold on a light wrist: refused naming
/// `controller.k_xi`, the joint and the largest stable value, which is then accepted.
#[test]
fn a_damping_gain_the_sampled_loop_cannot_hold_is_refused_with_the_bound() {
    let gain = |k7: &str| {
        let k7 = k7.to_string();
        move |t: String| {
            t.replace(
                "k_xi = [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 4.0]",
                &format!("k_xi = [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, {k7}]"),
            )
        }
    };
    let e = load(
        "kxi",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        |u| u,
        gain("300.0"),
    )
    .unwrap_err();
    assert!(
        e.contains("controller.k_xi") && e.contains("panda_joint7"),
        "{e}"
    );
    let most: f64 = e
        .split("at most ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no bound in: {e}"));
    assert!(most > 4.0 && most < 300.0, "{e}");
    let at_half = format!("{:.3}", most / 2.0);
    assert!(
        load(
            "kxi_half",
            "panda-eye-in-hand.toml",
            "panda.urdf",
            |u| u,
            gain(&at_half)
        )
        .is_ok()
    );
    let over = format!("{:.3}", most * 1.05);
    assert!(
        load(
            "kxi_over",
            "panda-eye-in-hand.toml",
            "panda.urdf",
            |u| u,
            gain(&over)
        )
        .is_err()
    );
}

/// The same for the hold mode's damping.
#[test]
fn a_hold_damping_the_sampled_loop_cannot_hold_is_refused() {
    let hold = |t: String| {
        t.replace(
            "hold_damping = [30.0, 30.0, 30.0, 30.0, 3.0, 3.0, 3.0]",
            "hold_damping = [30.0, 30.0, 30.0, 30.0, 3.0, 3.0, 300.0]",
        )
    };
    let e = load("hold", "panda-eye-in-hand.toml", "panda.urdf", |u| u, hold).unwrap_err();
    assert!(
        e.contains("controller.hold_damping") && e.contains("panda_joint7"),
        "{e}"
    );
}

/// A moving link with no mass, inertia or armature (the UR5's last, its payload removed): the
/// mass matrix is singular and the plant could not integrate a single tick. Refused naming the
/// joint.
#[test]
fn a_joint_that_moves_nothing_is_refused_by_name() {
    let massless = |u: String| {
        in_element(&u, "link", "wrist_3_link", |l| {
            let mut out = String::new();
            for line in l.lines() {
                let t = line.trim_start();
                if t.starts_with("<mass ") {
                    out += "<mass value=\"0\"/>";
                } else if t.starts_with("<inertia ") {
                    out += "<inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/>";
                } else {
                    out += line;
                }
                out.push('\n');
            }
            out
        })
    };
    let no_payload = |t: String| {
        t.lines()
            .map(|l| {
                if l.trim_start().starts_with("payload_kg") {
                    "payload_kg = 0.0".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let e = load(
        "massless",
        "ur5-eye-in-hand.toml",
        "ur5_robot.urdf",
        massless,
        no_payload,
    )
    .unwrap_err();
    assert!(e.contains("singular") && e.contains("wrist_3_joint"), "{e}");
}

/// A joint with almost no damping gain is not unstable (its mode stays just below 1): not
/// refused.
#[test]
fn a_joint_with_almost_no_damping_is_not_refused() {
    let zero = |t: String| {
        t.replace(
            "k_xi = [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 4.0]",
            "k_xi = [40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 1e-6]",
        )
    };
    let s = load(
        "kxi_zero",
        "panda-eye-in-hand.toml",
        "panda.urdf",
        |u| u,
        zero,
    );
    assert!(s.is_ok(), "{:?}", s.err());
}
