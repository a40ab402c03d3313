//! One test per validation rule: a shipped scenario with one value broken must be refused
//! with a message that names the key.

use runtime::scenario::{Scenario, ScenarioError};
use toml::{Table, Value};

fn base(name: &str) -> Table {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path)
        .unwrap()
        .parse::<Table>()
        .unwrap()
}

fn set(t: &mut Table, path: &str, v: Option<Value>) {
    let keys: Vec<&str> = path.split('.').collect();
    let mut cur = t;
    for k in &keys[..keys.len() - 1] {
        cur = cur
            .entry(k.to_string())
            .or_insert_with(|| Value::Table(Table::new()))
            .as_table_mut()
            .unwrap();
    }
    let last = keys[keys.len() - 1];
    match v {
        Some(v) => {
            cur.insert(last.to_string(), v);
        }
        None => {
            cur.remove(last);
        }
    }
}

fn load(t: &Table) -> Result<Scenario, ScenarioError> {
    Scenario::from_toml(&toml::to_string(t).unwrap())
}

/// The scenario `name` with `path` set to `v` (TOML syntax) or removed, must fail naming `key`
/// with a message containing `text`.
fn refuses(name: &str, path: &str, v: Option<&str>, key: &str, text: &str) {
    let mut t = base(name);
    let value = v.map(|s| {
        s.parse::<Table>()
            .map(|t| t["v"].clone())
            .unwrap_or_else(|_| format!("v = {s}").parse::<Table>().unwrap()["v"].clone())
    });
    set(&mut t, path, value);
    match load(&t) {
        Ok(_) => panic!("{path} = {v:?} was accepted"),
        Err(e) => {
            assert_eq!(e.key, key, "{path}: wrong key in `{e}`");
            assert!(
                e.to_string().contains(text),
                "{path}: `{e}` does not say `{text}`"
            );
            if !key.is_empty() {
                assert!(
                    e.to_string().contains(&format!("`{key}`")),
                    "`{e}` does not name `{key}`"
                );
            }
        }
    }
}

fn puma(path: &str, v: Option<&str>, key: &str, text: &str) {
    refuses("puma-eye-in-hand", path, v, key, text);
}

#[test]
fn shipped_scenarios_are_valid() {
    for name in [
        "paper-ideal",
        "puma-eye-in-hand",
        "puma-heavy-payload",
        "free-camera",
    ] {
        load(&base(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

fn heavy(path: &str, v: Option<&str>, key: &str, text: &str) {
    refuses("puma-heavy-payload", path, v, key, text);
}

#[test]
fn adaptation_values() {
    heavy(
        "controller.adaptation.gamma.mass",
        Some("-1.0"),
        "controller.adaptation.gamma.mass",
        "non-negative",
    );
    heavy(
        "controller.adaptation.gamma.viscous",
        Some("nan"),
        "controller.adaptation.gamma.viscous",
        "non-negative",
    );
    heavy(
        "controller.adaptation.gamma",
        Some("{ mass = 0.0, first_moment = 0.0, inertia = 0.0 }"),
        "controller.adaptation.gamma",
        "nothing would adapt",
    );
    heavy(
        "controller.adaptation.gamma.inertia",
        None,
        "controller.adaptation.gamma",
        "inertia",
    );
    heavy(
        "controller.adaptation.bounds.payload_kg",
        Some("-5.0"),
        "controller.adaptation.bounds.payload_kg",
        "non-negative",
    );
    heavy(
        "controller.adaptation.bounds",
        Some("{ mode = \"exact\", factor = -1.0 }"),
        "controller.adaptation.bounds.factor",
        "non-negative",
    );
    // Switched off, it is still checked.
    let mut t = base("puma-heavy-payload");
    set(
        &mut t,
        "controller.adaptation.enabled",
        Some(Value::Boolean(false)),
    );
    set(
        &mut t,
        "controller.adaptation.gamma.mass",
        Some(Value::Float(-1.0)),
    );
    assert_eq!(
        load(&t).unwrap_err().key,
        "controller.adaptation.gamma.mass"
    );
    refuses(
        "free-camera",
        "controller.adaptation",
        Some(
            "{ gamma = { mass = 1.0, first_moment = 0.0, inertia = 0.0 }, bounds = { mode = \"exact\", factor = 1.0 } }",
        ),
        "controller.adaptation",
        "only for an arm",
    );
}

/// An error repeats at most a few hundred bytes of what it was given: a 1 MB value on one
/// line and arrays nested 100 000 deep both get a short message that still names the key.
#[test]
fn an_error_does_not_echo_a_huge_input() {
    let text = std::fs::read_to_string(format!(
        "{}/../scenarios/puma-eye-in-hand.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let long = text.replace("fx = 800.0", &format!("fx = \"{}\"", "x".repeat(1 << 20)));
    let e = Scenario::from_toml(&long).unwrap_err();
    assert_eq!(e.key, "camera.fx", "{}", &e.to_string()[..200]);
    assert!(e.to_string().len() < 1000, "{} bytes", e.to_string().len());
    assert!(e.to_string().contains("more bytes)"), "{e}");
    let deep = text.replace(
        "duration_s = 10.0",
        &format!(
            "duration_s = {}{}",
            "[".repeat(100_000),
            "]".repeat(100_000)
        ),
    );
    let e = Scenario::from_toml(&deep).unwrap_err();
    assert!(e.to_string().len() < 1000, "{} bytes", e.to_string().len());
}

#[test]
fn unknown_keys_are_errors() {
    // toml's own message names the field and where it is; the error's key is its path.
    puma(
        "colour",
        Some("\"blue\""),
        "colour",
        "unknown field `colour`",
    );
    puma(
        "camera.fxx",
        Some("800.0"),
        "camera.fxx",
        "unknown field `fxx`",
    );
    puma(
        "plant.truth.mass",
        Some("1.0"),
        "plant.truth.mass",
        "unknown field `mass`",
    );
}

#[test]
fn wrong_types_and_variants_are_errors() {
    puma("duration_s", Some("\"ten\""), "duration_s", "duration_s");
    puma(
        "plant.kind",
        Some("\"puma\""),
        "plant.kind",
        "unknown variant `puma`",
    );
    puma(
        "observer.velocity_input",
        Some("\"guessed\""),
        "observer.velocity_input",
        "unknown variant `guessed`",
    );
    puma(
        "controller.k_c",
        Some("[1.0, 2.0]"),
        "controller.k_c",
        "k_c",
    );
}

#[test]
fn a_scenario_name_is_an_identifier_not_a_path() {
    puma(
        "name",
        Some("\"../../escaped\""),
        "name",
        "'/' is not allowed",
    );
    puma("name", Some("\"a/b\""), "name", "'/' is not allowed");
    puma(
        "name",
        Some("\"two\\nlines\""),
        "name",
        "'\\n' is not allowed",
    );
    puma("name", Some("\"café\""), "name", "is not allowed");
    let long = format!("\"{}\"", "x".repeat(65));
    puma("name", Some(&long), "name", "65 bytes long; at most 64");
    puma(
        "name",
        Some("\".hidden\""),
        "name",
        "must not start with a dot",
    );
    let mut t = base("puma-eye-in-hand");
    let ok = format!("v = \"{}\"", "Ab.9_-".repeat(10) + "abcd");
    set(
        &mut t,
        "name",
        Some(ok.parse::<Table>().unwrap()["v"].clone()),
    );
    let s = load(&t).expect("64 characters of letters, digits and ._- are a name");
    assert_eq!(s.spec.name.len(), 64);
}

#[test]
fn required_keys() {
    puma("name", Some("\" \""), "name", "must not be empty");
    puma("camera", None, "", "missing field `camera`");
    puma(
        "plant.initial_q_deg",
        None,
        "plant.initial_q_deg",
        "is required",
    );
    puma("controller.k_xi", None, "controller.k_xi", "is required");
    puma("controller.rho", None, "controller.rho", "is required");
}

#[test]
fn durations_periods_and_substeps() {
    puma(
        "duration_s",
        Some("0.0"),
        "duration_s",
        "must be finite and positive",
    );
    puma(
        "duration_s",
        Some("nan"),
        "duration_s",
        "must be finite and positive",
    );
    puma(
        "plant.period_us",
        Some("50"),
        "plant.period_us",
        "must be in 100..=100000",
    );
    puma(
        "plant.substeps",
        Some("0"),
        "plant.substeps",
        "must be in 1..=100",
    );
}

#[test]
fn plant_values() {
    puma(
        "plant.torque_limit_nm",
        Some("[97.6, 186.4, 0.0, 24.2, 20.1, 21.3]"),
        "plant.torque_limit_nm[2]",
        "positive",
    );
    puma(
        "plant.truth.mass_scale",
        Some("[1.0, -1.2, 0.8, 1.2, 0.8, 1.2]"),
        "plant.truth.mass_scale[1]",
        "positive",
    );
    puma(
        "plant.truth.payload_kg",
        Some("-0.5"),
        "plant.truth.payload_kg",
        "non-negative",
    );
    puma(
        "plant.mount.position_m",
        Some("[0.0, inf, 0.05]"),
        "plant.mount.position_m[1]",
        "must be finite",
    );
    puma(
        "plant.initial_q_deg",
        Some("[0.0, 45.0, -180.0, 0.0, -120.0, 0.0]"),
        "plant.initial_q_deg[4]",
        "outside the joint's limits",
    );
    puma(
        "plant.initial_q_deg",
        Some("[0.0, 45.0, -180.0, 0.0, 0.0, 0.0]"),
        "plant.initial_q_deg",
        "singular",
    );
    puma(
        "plant.initial_camera",
        Some("{ position_m = [0.0, 0.0, 1.0] }"),
        "plant.initial_camera",
        "only for kind = \"free-camera\"",
    );
}

#[test]
fn camera_values() {
    puma(
        "camera.fx",
        Some("-800.0"),
        "camera.fx",
        "must be finite and positive",
    );
    puma(
        "camera.height",
        Some("0.0"),
        "camera.height",
        "must be finite and positive",
    );
    puma("camera.cx", Some("nan"), "camera.cx", "must be finite");
    puma(
        "camera.rate_hz",
        Some("2000.0"),
        "camera.rate_hz",
        "must be in (0, 1000]",
    );
    puma(
        "camera.rate_hz",
        Some("0.0"),
        "camera.rate_hz",
        "must be in (0, 1000]",
    );
    puma(
        "camera.latency_s",
        Some("-0.001"),
        "camera.latency_s",
        "non-negative",
    );
    puma(
        "camera.latency_s",
        Some("2.0"),
        "camera.latency_s",
        "at most 1 s",
    );
    puma(
        "camera.noise_px",
        Some("-1.0"),
        "camera.noise_px",
        "non-negative",
    );
    puma(
        "camera.quantisation_px",
        Some("-1.0"),
        "camera.quantisation_px",
        "non-negative",
    );
    puma(
        "camera.frame_dropout",
        Some("1.0"),
        "camera.frame_dropout",
        "probability",
    );
    puma(
        "camera.point_dropout",
        Some("-0.1"),
        "camera.point_dropout",
        "probability",
    );
}

#[test]
fn target_and_goal() {
    puma(
        "target.points_m",
        Some("[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]]"),
        "target.points_m",
        "3 usable feature points, at least 4",
    );
    puma(
        "target.points_m",
        Some("[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.3, 0.0, 0.0]]"),
        "target.points_m",
        "on one line",
    );
    puma(
        "target.points_m",
        Some("[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.1, nan, 0.0]]"),
        "target.points_m[3]",
        "must be finite",
    );
    puma(
        "target.pose.position_m",
        Some("[2.0, 2.0, 0.1]"),
        "target",
        "not visible at the start",
    );
    puma(
        "goal.position_m",
        Some("[0.0, 0.0, 0.05]"),
        "goal",
        "not visible at the goal pose",
    );
}

#[test]
fn observer_values() {
    puma(
        "observer.k_e",
        Some("[10.0, 10.0, 10.0, 0.0, 10.0, 10.0]"),
        "observer.k_e[3]",
        "positive",
    );
    puma(
        "observer.condition_limit",
        Some("1.0"),
        "observer.condition_limit",
        "> 1",
    );
    puma(
        "observer.initial_estimate",
        Some("{ from = \"pose\", position_m = [0.0, 0.0, -0.4] }"),
        "observer.initial_estimate",
        "behind the camera",
    );
    puma(
        "observer.initial_estimate.position_error_m",
        Some("[0.0, nan, 0.0]"),
        "observer.initial_estimate.position_error_m[1]",
        "must be finite",
    );
}

#[test]
fn controller_values() {
    puma(
        "controller.k_c",
        Some("[1.5, 1.5, 1.5, 1.5, 1.5, -1.5]"),
        "controller.k_c[5]",
        "positive",
    );
    puma(
        "controller.k_xi",
        Some("[60.0, 0.0, 60.0, 6.0, 6.0, 6.0]"),
        "controller.k_xi[1]",
        "positive",
    );
    puma(
        "controller.epsilon",
        Some("0.0"),
        "controller.epsilon",
        "positive",
    );
    puma(
        "controller.rho",
        Some("{ mode = \"exact\", factor = -1.0 }"),
        "controller.rho.factor",
        "non-negative",
    );
    puma(
        "controller.rho",
        Some("{ mode = \"box\", mass_scale = -0.2, payload_kg = 0.5 }"),
        "controller.rho.mass_scale",
        "non-negative",
    );
    puma(
        "controller.jacobian_condition_limit",
        Some("0.5"),
        "controller.jacobian_condition_limit",
        "> 1",
    );
    puma(
        "controller.hold_damping",
        Some("[30.0, 30.0, 30.0, -3.0, 3.0, 3.0]"),
        "controller.hold_damping[3]",
        "non-negative",
    );
}

#[test]
fn deadlines_and_convergence() {
    puma(
        "deadlines.torque_us",
        Some("2000"),
        "deadlines.torque_us",
        "one plant period",
    );
    puma(
        "deadlines.vision_us",
        Some("0"),
        "deadlines.vision_us",
        "positive",
    );
    puma(
        "deadlines.safe_stop_after",
        Some("0"),
        "deadlines.safe_stop_after",
        "at least 1",
    );
    puma(
        "convergence.position_m",
        Some("0.0"),
        "convergence.position_m",
        "positive",
    );
}

#[test]
fn supervision() {
    puma(
        "supervision.on_failure",
        Some("\"reboot\""),
        "supervision.on_failure",
        "unknown variant `reboot`",
    );
    puma(
        "supervision.max_restarts",
        Some("101"),
        "supervision.max_restarts",
        "0..=100",
    );
    puma(
        "supervision.heartbeat_timeout_ms",
        Some("100"),
        "supervision.heartbeat_timeout_ms",
        "two heartbeats",
    );
    puma(
        "supervision.hung_after_ms",
        Some("250"),
        "supervision.hung_after_ms",
        "heartbeat_timeout_ms (300)..=600000",
    );
    puma(
        "supervision.restarts",
        Some("1"),
        "supervision.restarts",
        "unknown field `restarts`",
    );
    let mut t = base("puma-eye-in-hand");
    set(
        &mut t,
        "supervision.on_failure",
        Some(Value::String("restart".into())),
    );
    let s = load(&t).unwrap();
    assert_eq!(
        s.spec.supervision.on_failure,
        runtime::scenario::OnFailure::Restart
    );
    assert_eq!(s.spec.supervision.max_restarts, 3);
}

#[test]
fn free_camera_rules() {
    refuses(
        "free-camera",
        "controller.k_xi",
        Some("[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]"),
        "controller.k_xi",
        "only for an arm",
    );
    refuses(
        "free-camera",
        "observer.velocity_input",
        Some("\"measured\""),
        "observer.velocity_input",
        "must be \"commanded\"",
    );
    refuses(
        "free-camera",
        "plant.initial_camera",
        None,
        "plant.initial_camera",
        "is required",
    );
    refuses(
        "free-camera",
        "plant.initial_q_deg",
        Some("[0.0, 45.0, -180.0, 0.0, -45.0, 0.0]"),
        "plant.initial_q_deg",
        "only for an arm",
    );
}

#[test]
fn a_missing_file_names_the_path() {
    let e = Scenario::load(std::path::Path::new("/nonexistent/x.toml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/x.toml"), "{e}");
}

#[test]
fn faults_from_the_command_line_and_the_file() {
    use runtime::faults::FaultSpec;
    for (arg, text) in [
        ("kill@2", "which process?"),
        ("kill@2:observer:3", "`3` is one argument too many"),
        ("nan-torque@3:5", "`5` is one argument too many"),
        ("outliers@1:0.2:5", "`5` is one argument too many"),
        ("stall@1:observer:0.5:1", "`1` is one argument too many"),
        ("reboot@1", "unknown kind"),
        ("kill@x:plant", "the time is not a number"),
        ("late-torque@1:many", "the tick count is not a number"),
        ("move-target@1:far", "the shift is not a number"),
        ("move-target@1:0.05:left", "the turn is not a number"),
        ("move-target@1:0.05:30:1", "`1` is one argument too many"),
    ] {
        let e = FaultSpec::parse(arg).unwrap_err().to_string();
        assert!(e.contains(text) && e.contains("--fault"), "{arg}: {e}");
    }
    let with = |f: FaultSpec| {
        let mut s = load(&base("puma-eye-in-hand")).unwrap().spec;
        s.faults.push(f);
        Scenario::validate(s)
    };
    for (arg, key, text) in [
        (
            "drop-frames@2:0",
            "faults[0].duration_s",
            "must be positive for drop-frames",
        ),
        ("kill@2:robot", "faults[0].process", "got `robot`"),
        ("kill@11:plant", "faults[0].at_s", "within the run"),
        ("late-torque@1:0", "faults[0].ticks", "at least 1"),
        ("move-target@2:1.5", "faults[0].shift_m", "within +-1 m"),
        (
            "move-target@2:0:200",
            "faults[0].turn_deg",
            "within +-180 deg",
        ),
    ] {
        let e = with(FaultSpec::parse(arg).unwrap()).unwrap_err();
        assert_eq!(e.key, key, "{arg}: {e}");
        assert!(e.to_string().contains(text), "{arg}: {e}");
    }
    // From a file: parameters the kind does not take are refused, not ignored.
    let mut f = FaultSpec::parse("kill@2:plant").unwrap();
    f.ticks = 5;
    assert_eq!(with(f).unwrap_err().key, "faults[0].ticks");
    let mut f = FaultSpec::parse("nan-frame@2").unwrap();
    f.duration_s = 1.0;
    assert_eq!(with(f).unwrap_err().key, "faults[0].duration_s");
    let mut f = FaultSpec::parse("kill@2:plant").unwrap();
    f.magnitude_px = Some(10.0);
    assert_eq!(with(f).unwrap_err().key, "faults[0].magnitude_px");
    let mut f = FaultSpec::parse("outliers@2:0.1").unwrap();
    f.magnitude_px = Some(-1.0);
    assert_eq!(with(f).unwrap_err().key, "faults[0].magnitude_px");
    let mut f = FaultSpec::parse("outliers@2:0.1").unwrap();
    f.shift_m = Some(0.1);
    assert_eq!(with(f).unwrap_err().key, "faults[0].shift_m");
    let mut f = FaultSpec::parse("drop-frames@2:0.1").unwrap();
    f.turn_deg = Some(10.0);
    assert_eq!(with(f).unwrap_err().key, "faults[0].turn_deg");
    assert!(with(FaultSpec::parse("stall@2:observer:0.5").unwrap()).is_ok());
    let f = FaultSpec::parse("move-target@2:0.03:150").unwrap();
    assert_eq!((f.shift(), f.turn()), (0.03, 150.0));
    assert!(with(f).is_ok());
}

#[test]
fn vision_values() {
    puma(
        "vision.lost_after_s",
        Some("0"),
        "vision.lost_after_s",
        "positive",
    );
    // Shorter than a frame period plus the latency: every frame would come after the loss.
    puma(
        "vision.lost_after_s",
        Some("0.02"),
        "vision.lost_after_s",
        "not longer than a frame period",
    );
    puma(
        "vision.safe_stop_after_s",
        Some("-1"),
        "vision.safe_stop_after_s",
        "positive",
    );
    puma(
        "vision.settle_frames",
        Some("0"),
        "vision.settle_frames",
        "at least 1",
    );
    puma(
        "vision.reinit_after",
        Some("0"),
        "vision.reinit_after",
        "at least 1",
    );
    puma(
        "vision.correction_hold_s",
        Some("0"),
        "vision.correction_hold_s",
        "positive",
    );
    puma(
        "vision.lost",
        Some("1"),
        "vision.lost",
        "unknown field `lost`",
    );
    puma(
        "controller.joint_limit_margin_deg",
        Some("90"),
        "controller.joint_limit_margin_deg",
        "[0, 90)",
    );
    puma(
        "controller.posture_hold_gain",
        Some("0"),
        "controller.posture_hold_gain",
        "positive",
    );
}

/// The README's validation rules that had no test of their own.
#[test]
fn the_rest_of_the_readmes_rules() {
    puma(
        "observer.max_residual_px",
        Some("0.0"),
        "observer.max_residual_px",
        "must be finite and positive",
    );
    puma(
        "convergence.rotation_deg",
        Some("-0.2"),
        "convergence.rotation_deg",
        "must be finite and positive",
    );
    puma(
        "deadlines.estimate_us",
        Some("0"),
        "deadlines.estimate_us",
        "must be positive",
    );
    puma(
        "deadlines.torque_us",
        Some("0"),
        "deadlines.torque_us",
        "must be in 1..=1000",
    );
    puma(
        "supervision.stop_hold_ms",
        Some("10001"),
        "supervision.stop_hold_ms",
        "must be in 0..=10000",
    );
    puma(
        "controller.rho.payload_kg",
        Some("-0.5"),
        "controller.rho.payload_kg",
        "must be finite and non-negative",
    );
    puma(
        "observer.initial_estimate.rotation_error_deg",
        Some("[1.0, nan, 0.0]"),
        "observer.initial_estimate.rotation_error_deg[1]",
        "must be finite",
    );
    puma(
        "controller.robust",
        None,
        "controller.robust",
        "is required",
    );
    puma(
        "controller.epsilon",
        None,
        "controller.epsilon",
        "is required",
    );
}

/// An arm from a URDF: its lists one per joint, its keys named, its file and links checked.
/// (The shipped files' `../robots/` paths resolve from this crate's folder, where the tests
/// run.)
#[test]
fn urdf_arm_rules() {
    let s = load(&base("panda-eye-in-hand")).expect("the Panda scenario is valid");
    assert_eq!(s.dof(), 7);
    assert_eq!(s.arm.as_ref().unwrap().joint_names[6], "panda_joint7");
    refuses(
        "panda-eye-in-hand",
        "plant.initial_q_deg",
        Some("[0.0, -30.0, 0.0, -120.0, 0.0, 90.0]"),
        "plant.initial_q_deg",
        "has 6 entries; the arm has 7 joints",
    );
    refuses(
        "panda-eye-in-hand",
        "controller.k_xi",
        Some("[40.0, 40.0, 40.0, 40.0, 4.0, 4.0, 4.0, 4.0]"),
        "controller.k_xi",
        "has 8 entries",
    );
    refuses(
        "panda-eye-in-hand",
        "plant.urdf.tip_link",
        Some("\"panda_link9\""),
        "plant.urdf.tip_link",
        "`panda_link9` is not in the URDF",
    );
    refuses(
        "panda-eye-in-hand",
        "plant.urdf.path",
        Some("\"no/such.urdf\""),
        "plant.urdf.path",
        "cannot read URDF",
    );
    refuses(
        "panda-eye-in-hand",
        "controller.hold_damping",
        None,
        "controller.hold_damping",
        "is required for kind = \"urdf\"",
    );
    refuses(
        "panda-eye-in-hand",
        "controller.rest_q_deg",
        Some("[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]"),
        "controller.rest_q_deg[3]",
        "outside the joint's limits",
    );
    refuses(
        "ur5-eye-in-hand",
        "controller.null_space_gain",
        Some("1.0"),
        "controller.null_space_gain",
        "only for an arm of more than 6 joints",
    );
    refuses(
        "puma-eye-in-hand",
        "plant.urdf",
        Some("{ path = \"x.urdf\", base_link = \"a\", tip_link = \"b\" }"),
        "plant.urdf",
        "only for kind = \"urdf\"",
    );
    refuses(
        "ur5-eye-in-hand",
        "plant.truth.physical_link3",
        Some("true"),
        "plant.truth.physical_link3",
        "only for kind = \"puma560\"",
    );
}

/// scenarios.md's box: ρ_i = mass_scale·|θ0_i| for the ten inertial parameters of every link,
/// the payload's change on the last link's, and no uncertainty (ρ = 0) in the armature and
/// the viscous friction.
#[test]
fn the_box_bound_is_the_one_the_manual_states() {
    use model::robot::PARAMS_PER_JOINT as P;
    let mut t = base("puma-eye-in-hand");
    set(
        &mut t,
        "controller.rho",
        Some(Value::Table(
            "mode = \"box\"\nmass_scale = 0.2\npayload_kg = 0.5"
                .parse::<Table>()
                .unwrap(),
        )),
    );
    set(
        &mut t,
        "plant.truth.physical_link3",
        Some(Value::Boolean(false)),
    );
    let s = load(&t).unwrap();
    let arm = s.arm.as_ref().unwrap();
    let theta0 = arm.nominal.dynamics.theta();
    let n = arm.nominal.dof();
    for j in 0..n {
        assert_eq!(arm.rho[P * j + 10], 0.0, "joint {j}'s armature");
        assert_eq!(arm.rho[P * j + 11], 0.0, "joint {j}'s viscous friction");
        if j + 1 < n {
            for k in 0..10 {
                let i = P * j + k;
                assert!(
                    (arm.rho[i] - 0.2 * theta0[i].abs()).abs() <= 1e-12 * theta0[i].abs().max(1.0),
                    "joint {j} parameter {k}: ρ {} against 0.2·|θ0| {}",
                    arm.rho[i],
                    0.2 * theta0[i].abs()
                );
            }
        }
    }
    // The last link's mass: its own share plus the payload's 0.5 kg.
    let m = P * (n - 1);
    assert!((arm.rho[m] - (0.2 * theta0[m].abs() + 0.5)).abs() < 1e-12);
    let page = std::fs::read_to_string(format!(
        "{}/../docs/scenarios.md",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let flat = page.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(flat.contains(
        "The armature and the viscous friction have no uncertainty in the box (their ρ is 0)."
    ));
}
