//! The run report of DESIGN.md: from the per-tick record of a run (ground truth, estimate,
//! controller telemetry) to `report.json`, `report.txt`, the trajectory CSV and SVG plots.
//! Theorem 1 is checked here: x = [ξ; e] from ground truth against the ball of radius ω.

use crate::svg::{Plot, Series};
use model::camera::{Features, MAX_POINTS};
use model::robot::JointVector;
use model::se3::{RigidMotion, b_matrix, e_r, log_so3, phi};
use nalgebra::{Matrix6, Vector6};
use runtime::scenario::Scenario;
use serde_json::Value;
use std::io::Write;
use std::path::Path;

mod accumulator;
pub mod figures;
pub mod parameters;
pub mod schema;
pub mod vision;
pub use accumulator::{Accumulator, Decimated, PLOT_POINTS, Plotted};

/// One tick of a run as recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    pub tick: u64,
    pub q: JointVector,
    pub qd: JointVector,
    /// The command applied over the next period: joint torque, or the free camera's u_c
    /// (its first six entries).
    pub command: JointVector,
    /// The true g_co.
    pub truth: RigidMotion,
    /// The observer's (p̄, R̄).
    pub estimate: RigidMotion,
    pub u_c: Vector6<f64>,
    pub u_e: Vector6<f64>,
    /// ξ = q̇ − J_b⁻¹ u_c (zero for the free camera).
    pub xi: JointVector,
    /// Controller mode (0 track, 1 singular hold, 2 invalid input) and plant flag bits.
    pub mode: u8,
    pub flags: u32,
    /// The observer's [`runtime::contract::VisionState`] code and the estimate's age (ticks
    /// since the capture of its last accepted frame), and its re-initialisations so far.
    pub vision: u8,
    pub age_ticks: u64,
    pub reinitialisations: u32,
    /// ½θ̃ᵀΓ⁻¹θ̃ for the θ̂ the controller used (`parameters::storage_term`; 0 without
    /// adaptation): W's parameter term.
    pub w_theta: f64,
}

/// A published camera frame, for the feature-track plot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    pub publish_tick: u64,
    pub capture_tick: u64,
    pub seq: u64,
    pub features: Features,
}

/// Quantities derived from a row with the true robot: the paper's errors on the true pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derived {
    /// e_c and e_e of eqs. (18)–(19) on the true pose.
    pub e_c: Vector6<f64>,
    pub e_e: Vector6<f64>,
    /// ‖x‖, x = [ξ; e].
    pub norm_x: f64,
    /// V of eq. (26) and W of eq. (45) (W = V for the free camera).
    pub v: f64,
    pub w: f64,
    /// u ᵀν of eq. (28), with ν of eq. (25).
    pub u_nu: f64,
    pub position_error: f64,
    pub rotation_error: f64,
    pub estimation_position_error: f64,
    pub estimation_rotation_error: f64,
}

fn vec6(p: nalgebra::Vector3<f64>, r: nalgebra::Vector3<f64>) -> Vector6<f64> {
    Vector6::new(p.x, p.y, p.z, r.x, r.y, r.z)
}

/// The derived quantities of one row.
pub fn derive(scenario: &Scenario, row: &Row) -> Derived {
    let g = &scenario.goal;
    let t = &row.truth;
    let r_ec = t.r * g.r.transpose();
    let r_ee = row.estimate.r.transpose() * t.r;
    let p_ec = t.p - g.p;
    let p_ee = t.p - row.estimate.p;
    let e_c = vec6(p_ec, e_r(&r_ec));
    let e_e = vec6(p_ee, e_r(&r_ee));
    let v = 0.5 * p_ec.norm_squared() + phi(&r_ec) + 0.5 * p_ee.norm_squared() + phi(&r_ee);
    let kinetic = match &scenario.arm {
        Some(a) => a
            .truth
            .kinematics(&row.q)
            .map(|k| 0.5 * row.xi.dot(&(k.crba() * row.xi)))
            .unwrap_or(f64::NAN),
        None => 0.0,
    };
    let nu_c = -(b_matrix(&g.p) * e_c);
    let u_nu = row.u_c.dot(&nu_c) - row.u_e.dot(&e_e);
    let norm_x = (row.xi.norm_squared() + e_c.norm_squared() + e_e.norm_squared()).sqrt();
    Derived {
        e_c,
        e_e,
        norm_x,
        v,
        w: v + kinetic + row.w_theta,
        u_nu,
        position_error: p_ec.norm(),
        rotation_error: log_so3(&r_ec).norm(),
        estimation_position_error: p_ee.norm(),
        estimation_rotation_error: log_so3(&r_ee).norm(),
    }
}

/// Theorem 1's radius `ω = (Σ ε_i ρ_i / (4 λ_min(Q)))^½` with Q = diag(K_ξ, Bᵀ K_c B, K_e),
/// and λ_min(Q). None for the free camera.
pub fn uub_radius(scenario: &Scenario) -> Option<(f64, f64)> {
    let arm = scenario.arm.as_ref()?;
    let b = b_matrix(&scenario.goal.p);
    let kc = Matrix6::from_diagonal(&Vector6::from_column_slice(&scenario.spec.controller.k_c));
    let k = b.transpose() * kc * b;
    let lam_k = k.symmetric_eigenvalues().min();
    let n = arm.nominal.dof();
    let k_xi_min = arm.k_xi.as_slice()[..n]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let lam = k_xi_min.min(lam_k).min(scenario.k_e().min());
    let sum: f64 = arm
        .epsilon
        .iter()
        .zip(arm.rho.iter())
        .map(|(e, r)| e * r)
        .sum();
    Some(((sum / (4.0 * lam)).sqrt(), lam))
}

/// The share of the run over which the ultimate bound is judged: its last quarter.
pub const ULTIMATE_WINDOW: f64 = 0.25;

/// The summary of a run; `json` is report.json.
#[derive(Clone, Debug)]
pub struct Summary {
    /// report.json as written (the executive adds its own sections).
    pub json: Value,
    /// The typed core of it.
    pub report: schema::RunReport,
    pub converged: bool,
    pub uub_held: Option<bool>,
}

/// Extra facts about a run that the record alone does not hold.
#[derive(Clone, Debug, Default)]
pub struct RunFacts {
    pub mode: String,
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    pub frames_dropped: u64,
    pub deadlines: Value,
    pub safe_stop: bool,
    pub faults: Vec<String>,
    pub processes: Value,
    pub wall_time_s: f64,
    /// The controller's last θ̂ (its telemetry), for the parameter check.
    pub theta_hat: Option<model::robot::Theta>,
}

/// The summary of a run held in memory (`bench sim`): the rows fed to an [`Accumulator`],
/// the same code that `executive run` feeds as the rows arrive.
pub fn summarise(
    scenario: &Scenario,
    rows: &[Row],
    derived: &[Derived],
    frames: &[FrameRecord],
    facts: &RunFacts,
) -> Summary {
    accumulate(scenario, rows, derived, frames).summary(scenario, facts)
}

fn accumulate(
    scenario: &Scenario,
    rows: &[Row],
    derived: &[Derived],
    frames: &[FrameRecord],
) -> Accumulator {
    let mut acc = Accumulator::new(scenario);
    for (r, d) in rows.iter().zip(derived) {
        acc.push_derived(scenario, r, d);
    }
    for f in frames {
        acc.push_frame(*f);
    }
    acc
}

/// A short human-readable summary.
pub fn text(summary: &Summary) -> String {
    let j = &summary.json;
    let f = sci;
    let mut s = format!(
        "scenario {}  mode {}  {} ticks, {} camera frames\n",
        j["scenario"].as_str().unwrap_or(""),
        j["mode"].as_str().unwrap_or(""),
        j["ticks"],
        j["camera_frames"]
    );
    if j["ticks"].as_u64() == Some(0) {
        s += "no tick has a complete record (plant state, estimate and torque): nothing to evaluate\n";
        return s;
    }
    s += &format!(
        "final pose error      {} m, {} rad ({:.4} deg)\n",
        f(&j["final"]["position_error_m"]),
        f(&j["final"]["rotation_error_rad"]),
        j["final"]["rotation_error_rad"]
            .as_f64()
            .unwrap_or(f64::NAN)
            .to_degrees()
    );
    s += &format!(
        "final estimation error {} m, {} rad\n",
        f(&j["final"]["estimation_position_error_m"]),
        f(&j["final"]["estimation_rotation_error_rad"])
    );
    let u = &j["ultimate"];
    s += &format!(
        "over the {}: pose error rms {} m, {} rad; max {} m, {} rad\n",
        u["window"].as_str().unwrap_or(""),
        f(&u["position_error_m"]["rms"]),
        f(&u["rotation_error_rad"]["rms"]),
        f(&u["position_error_m"]["max"]),
        f(&u["rotation_error_rad"]["max"])
    );
    s += &format!(
        "converged (final error within {} m, {} deg): {}\n",
        j["convergence"]["position_m"], j["convergence"]["rotation_deg"], summary.converged
    );
    if let Some(f) = &summary.report.state_failure {
        s += &format!(
            "state: {} first at tick {} ({:.3} s): joint {} q = {} rad, qd = {} rad/s\n",
            f.what,
            f.tick,
            f.time_s,
            f.joint,
            sci(&Value::from(f.q_rad)),
            sci(&Value::from(f.qd_rad_s))
        );
    }
    if !j["uub"].is_null() {
        s += &uub_lines(j);
    }
    if let Some(p) = &summary.report.parameters {
        s += &parameter_lines(p);
    }
    s += &vision::lines(&summary.report.vision);
    if !j["passivity"].is_null() {
        let p = &j["passivity"];
        s += &format!(
            "passivity (eq. 29): V(T) - V(0) = {}, integral of u'nu = {}, worst residual {}\n",
            f(&p["delta_v"]),
            f(&p["integral_u_nu"]),
            f(&p["max_abs_residual"])
        );
    }
    if let Some(c) = j
        .get("comparison")
        .and_then(|c| c.get("without_adaptation"))
    {
        s += &format!(
            "adaptation off (robust law on theta0): final error {} m, {} rad; converged: {}\n",
            f(&c["final"]["position_error_m"]),
            f(&c["final"]["rotation_error_rad"]),
            c["converged"]
        );
    }
    if let Some(c) = j.get("comparison").filter(|c| c.get("nominal").is_some()) {
        s += &format!(
            "robust term off: final error {} m, {} rad; max |x| over the window {}\n",
            f(&c["nominal"]["final"]["position_error_m"]),
            f(&c["nominal"]["final"]["rotation_error_rad"]),
            f(&c["nominal"]["uub"]["norm_x_max_after_settle"])
        );
    }
    if j["sim_to_wall_ratio"].is_number() {
        s += &format!(
            "simulated/wall time: {:.1}x\n",
            j["sim_to_wall_ratio"].as_f64().unwrap_or(0.0)
        );
    }
    s
}

/// A number of report.json as report.txt prints it (`n/a` when absent).
fn sci(v: &Value) -> String {
    v.as_f64().map_or("n/a".into(), |x| format!("{x:.3e}"))
}

/// Theorem 1's check in report.txt: ω against ‖x‖, where the run settled, and W (W_a with the
/// parameter update) outside the ball.
fn uub_lines(uub: &Value) -> String {
    let f = sci;
    let mut s = String::new();
    let u = &uub["uub"];
    s += &format!(
        "Theorem 1: omega {}  max |x| over the {} {}  held: {}  (ratio {:.3})\n",
        f(&u["omega"]),
        u["window"].as_str().unwrap_or(""),
        f(&u["norm_x_max_after_settle"]),
        u["held"],
        u["ratio_to_omega"].as_f64().unwrap_or(f64::NAN)
    );
    if uub["parameters"]["within_rho"] == false {
        s += "           (its assumption |theta - theta0| <= rho does not hold: see parameters)\n";
    }
    if let Some(n) = u["nonfinite_ticks"].as_u64().filter(|n| *n > 0) {
        s += &format!(
            "           not held: |x| is not finite on {n} ticks, the first at {} s (the run diverged)\n",
            u["first_nonfinite_s"]
                .as_f64()
                .map_or("?".into(), |t| format!("{t:.3}"))
        );
    }
    s += &format!(
        "           {}; {} not decreasing on {} of {} ticks outside the ball\n",
        u["settle_time_s"]
            .as_f64()
            .map_or("never settles".into(), |t| format!("settles at {t:.3} s")),
        if uub["parameters"]["adaptation"] == true {
            "W_a (W plus the parameter term)"
        } else {
            "W"
        },
        u["w_not_decreasing_outside_ball"],
        u["ticks_outside_ball"]
    );
    s
}

/// The parameter check in report.txt: the bound's assumption, and θ̂'s way to θ.
fn parameter_lines(check: &schema::ParameterCheck) -> String {
    let outside: Vec<String> = check
        .groups
        .iter()
        .filter(|g| g.outside > 0)
        .map(|g| {
            format!(
                "{} {} of {} (worst {} by {:.3e} {})",
                g.group,
                g.outside,
                g.components,
                g.worst_at,
                g.worst_excess,
                parameters::unit(&g.group)
            )
        })
        .collect();
    let mut s = if check.within_rho {
        "parameters: the true theta is inside theta0 +- rho (the robust law's assumption)
"
        .into()
    } else {
        format!(
            "parameters: the true theta is OUTSIDE theta0 +- rho, so omega does not bound the run: {}
",
            outside.join("; ")
        )
    };
    if check.adaptation {
        let moved: Vec<String> = check
            .groups
            .iter()
            .filter(|g| g.distance_initial > 0.0)
            .map(|g| {
                format!(
                    "{} {:.3e} -> {}",
                    g.group,
                    g.distance_initial,
                    g.distance_final
                        .map_or("n/a".into(), |d| format!("{d:.3e}"))
                )
            })
            .collect();
        s += &format!(
            "            adaptation: theta inside the projection box: {}; |theta_hat - theta| {}
",
            check.within_projection.unwrap_or(false),
            moved.join(", ")
        );
    }
    s
}

/// Writes report.json, report.txt, trajectory.csv and the plots into `dir`, from a run held
/// in memory.
pub fn write(
    dir: &Path,
    scenario: &Scenario,
    summary: &Summary,
    rows: &[Row],
    derived: &[Derived],
    frames: &[FrameRecord],
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let mut csv = Trajectory::create(&dir.join("trajectory.csv"), scenario)?;
    for (r, d) in rows.iter().zip(derived) {
        csv.row(r, d)?;
    }
    csv.finish()?;
    write_summary(dir, summary)?;
    write_plots(dir, scenario, &accumulate(scenario, rows, derived, frames))
}

/// Writes report.json and report.txt.
pub fn write_summary(dir: &Path, summary: &Summary) -> std::io::Result<()> {
    let mut json = serde_json::to_string_pretty(&summary.json).map_err(std::io::Error::other)?;
    json.push('\n');
    runtime::owned::write_whole(&dir.join("report.json"), json)?;
    runtime::owned::write_whole(&dir.join("report.txt"), text(summary))
}

/// One row of trajectory.csv every this many ticks: every tick up to
/// `output.trajectory_max_rows` ticks, evenly fewer beyond (about 1.2 kB a row).
pub fn trajectory_stride(scenario: &Scenario) -> u64 {
    (scenario.ticks + 1)
        .div_ceil(scenario.spec.output.trajectory_max_rows.max(1))
        .max(1)
}

/// Rows trajectory.csv will have (0 when it is off).
pub fn trajectory_rows(scenario: &Scenario) -> u64 {
    if scenario.spec.output.trajectory_max_rows == 0 {
        return 0;
    }
    (scenario.ticks + 1).div_ceil(trajectory_stride(scenario))
}

/// trajectory.csv, written row by row as a run goes.
pub struct Trajectory {
    w: std::io::BufWriter<std::fs::File>,
    period_s: f64,
    stride: u64,
    /// Joints of the arm (6 for the free camera's velocity command).
    n: usize,
}

impl Trajectory {
    /// Creates the file and writes its header.
    pub fn create(path: &Path, scenario: &Scenario) -> std::io::Result<Self> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        let mut head = vec!["t".to_string()];
        let joints = scenario.dof();
        for (name, n) in [
            ("q", joints),
            ("qd", joints),
            ("cmd", joints),
            ("e_c", 6),
            ("e_e", 6),
            ("xi", joints),
            ("u_c", 6),
            ("u_e", 6),
        ] {
            for i in 1..=n {
                head.push(format!("{name}{i}"));
            }
        }
        head.extend(
            [
                "norm_x",
                "W",
                "V",
                "pos_err_m",
                "rot_err_rad",
                "est_pos_err_m",
                "est_rot_err_rad",
                "mode",
                "flags",
            ]
            .map(String::from),
        );
        writeln!(w, "{}", head.join(","))?;
        Ok(Self {
            w,
            period_s: scenario.period_s,
            stride: trajectory_stride(scenario),
            n: joints,
        })
    }

    /// Writes the row if its tick is on the stride. Every number is the shortest text that
    /// reads back to the same f64 (zmij: several times faster than `{}`, on the recorder's
    /// path once per tick).
    pub fn row(&mut self, row: &Row, derived: &Derived) -> std::io::Result<()> {
        if !row.tick.is_multiple_of(self.stride) {
            return Ok(());
        }
        let mut b = zmij::Buffer::new();
        let w = &mut self.w;
        w.write_all(b.format(row.tick as f64 * self.period_s).as_bytes())?;
        let n = self.n;
        for v in [
            &row.q.as_slice()[..n],
            &row.qd.as_slice()[..n],
            &row.command.as_slice()[..n],
            derived.e_c.as_slice(),
            derived.e_e.as_slice(),
            &row.xi.as_slice()[..n],
            row.u_c.as_slice(),
            row.u_e.as_slice(),
        ] {
            for x in v.iter() {
                w.write_all(b",")?;
                w.write_all(b.format(*x).as_bytes())?;
            }
        }
        for x in [
            derived.norm_x,
            derived.w,
            derived.v,
            derived.position_error,
            derived.rotation_error,
            derived.estimation_position_error,
            derived.estimation_rotation_error,
        ] {
            w.write_all(b",")?;
            w.write_all(b.format(x).as_bytes())?;
        }
        writeln!(w, ",{},{}", row.mode, row.flags)
    }

    pub fn finish(mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

/// The four SVG plots, from the decimated rows and frames of `acc`.
pub fn write_plots(dir: &Path, scenario: &Scenario, acc: &Accumulator) -> std::io::Result<()> {
    let kept = acc.plot.items();
    let t: Vec<f64> = kept
        .iter()
        .map(|p| p.row.tick as f64 * scenario.period_s)
        .collect();
    runtime::owned::write_whole(&dir.join("errors.svg"), errors_plot(scenario, kept, &t))?;
    runtime::owned::write_whole(&dir.join("uub.svg"), uub_plot(scenario, kept, &t))?;
    runtime::owned::write_whole(&dir.join("commands.svg"), commands_plot(scenario, kept, &t))?;
    runtime::owned::write_whole(
        &dir.join("features.svg"),
        features_plot(scenario, acc.frame_plot.items()),
    )
}

/// A plot against time.
fn time_plot<'a>(title: &'a str, y_label: &'a str, log_y: bool) -> Plot<'a> {
    Plot {
        title,
        x_label: "t (s)",
        y_label,
        log_y,
        invert_y: false,
        x_range: None,
        y_range: None,
        hlines: vec![],
    }
}

/// One derived figure of every kept row.
fn column(kept: &[Plotted], f: impl Fn(&Derived) -> f64) -> Vec<f64> {
    kept.iter().map(|p| f(&p.derived)).collect()
}

/// The true pose error and the estimation error, against the convergence targets.
fn errors_plot(scenario: &Scenario, kept: &[Plotted], t: &[f64]) -> String {
    let pe = column(kept, |d| d.position_error);
    let re = column(kept, |d| d.rotation_error);
    let ep = column(kept, |d| d.estimation_position_error);
    let er = column(kept, |d| d.estimation_rotation_error);
    let mut p = time_plot(
        "Pose and estimation errors (true pose)",
        "error (m, rad)",
        true,
    );
    p.hlines = vec![
        (
            scenario.spec.convergence.position_m,
            "position target".into(),
        ),
        (
            scenario.spec.convergence.rotation_deg.to_radians(),
            "rotation target".into(),
        ),
    ];
    p.render(&[
        Series::line("|p - p_d| (m)", t, &pe),
        Series::line("angle(R R_d') (rad)", t, &re),
        Series::line("|p - p_bar| (m)", t, &ep),
        Series::line("angle(R_bar' R) (rad)", t, &er),
    ])
}

/// ‖x‖ and W against Theorem 1's radius ω.
fn uub_plot(scenario: &Scenario, kept: &[Plotted], t: &[f64]) -> String {
    let nx = column(kept, |d| d.norm_x);
    let w = column(kept, |d| d.w);
    let title = if scenario.arm.is_some() {
        "|x| against Theorem 1's radius omega"
    } else {
        "|x| and V = W (free camera: no Theorem 1)"
    };
    let mut p = time_plot(title, "|x|, W", true);
    if let Some((omega, _)) = uub_radius(scenario) {
        p.hlines = vec![(omega, format!("omega = {omega:.3e}"))];
    }
    p.render(&[
        Series::line("|x|", t, &nx),
        Series::line("W (eq. 45)", t, &w),
    ])
}

/// The joint torques (or the free camera's body velocity).
fn commands_plot(scenario: &Scenario, kept: &[Plotted], t: &[f64]) -> String {
    let cmds: Vec<Vec<f64>> = (0..6)
        .map(|j| kept.iter().map(|p| p.row.command[j]).collect())
        .collect();
    let (title, labels) = if scenario.arm.is_some() {
        (
            "Joint torques",
            ["tau1 (N m)", "tau2", "tau3", "tau4", "tau5", "tau6"],
        )
    } else {
        (
            "Camera body velocity u_c",
            ["v_x (m/s)", "v_y", "v_z", "w_x (rad/s)", "w_y", "w_z"],
        )
    };
    let series: Vec<Series<'_>> = (0..6)
        .map(|j| Series::line(labels[j], t, &cmds[j]))
        .collect();
    time_plot(title, "command", false).render(&series)
}

/// The feature tracks of the published frames in the image.
fn features_plot(scenario: &Scenario, frames: &[FrameRecord]) -> String {
    let n = scenario.target.len().min(MAX_POINTS);
    let mut us: Vec<Vec<f64>> = vec![Vec::new(); n];
    let mut vs: Vec<Vec<f64>> = vec![Vec::new(); n];
    for f in frames {
        for i in 0..n {
            if f.features.is_valid(i) {
                us[i].push(f.features.f[i].x);
                vs[i].push(f.features.f[i].y);
            }
        }
    }
    let names: Vec<String> = (0..n).map(|i| format!("point {i}")).collect();
    let series: Vec<Series<'_>> = (0..n)
        .map(|i| Series {
            label: &names[i],
            x: &us[i],
            y: &vs[i],
            points: true,
        })
        .collect();
    let img = Plot {
        title: "Feature tracks in the image (published frames)",
        x_label: "u (px)",
        y_label: "v (px)",
        log_y: false,
        invert_y: true,
        x_range: Some((0.0, scenario.intrinsics.width())),
        y_range: Some((0.0, scenario.intrinsics.height())),
        hlines: vec![],
    };
    img.render(&series)
}

/// The deadline paths of a report as a text table (µs).
pub fn deadline_table(deadlines: &Value) -> String {
    let mut t = format!(
        "{:<28} {:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "path (us)", "samples", "misses", "p50", "p99", "p99.9", "max", "deadline"
    );
    if let Some(m) = deadlines.as_object() {
        for (k, v) in m {
            let us = |key: &str| {
                v[key]
                    .as_f64()
                    .map_or("-".into(), |x| format!("{:.1}", x / 1000.0))
            };
            t += &format!(
                "{:<28} {:>8} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
                k,
                v["samples"].to_string(),
                v["misses"].to_string(),
                us("p50_ns"),
                us("p99_ns"),
                us("p999_ns"),
                us("max_ns"),
                us("deadline_ns")
            );
        }
    }
    t
}

/// The run log's per-topic counts as text.
pub fn recording_table(recording: &Value) -> String {
    let mut t = format!(
        "{:<22} {:>10} {:>10} {:>6} {:>9}\n",
        "topic (run.mcap)", "published", "recorded", "lost", "restarts"
    );
    let show = |v: &Value| match v {
        Value::Null => "?".to_string(),
        v => v.to_string(),
    };
    if let Some(m) = recording.as_object() {
        for (k, v) in m.iter().filter(|(_, v)| v.is_object()) {
            t += &format!(
                "{:<22} {:>10} {:>10} {:>6} {:>9}{}\n",
                k,
                show(&v["published"]),
                show(&v["recorded"]),
                show(&v["lost"]),
                show(&v["publisher_restarts"]),
                v["note"]
                    .as_str()
                    .map_or(String::new(), |n| format!("  ({n})"))
            );
        }
    }
    t
}

/// What happened around each injected fault, as text: torque misses in the second before and
/// after, then in the second after: controller hold ticks, plant safe-stop ticks, frames the
/// observer rejected, frames recorded of those expected; and the executive's reactions.
pub fn fault_table(windows: &Value) -> String {
    let Some(a) = windows.as_array().filter(|a| !a.is_empty()) else {
        return String::new();
    };
    let mut t = format!(
        "{:>8} {:<48} {:>8} {:>8} {:>6} {:>6} {:>9} {:>7}\n",
        "t (s)", "fault", "miss -1s", "miss +1s", "hold", "safe", "rejected", "frames"
    );
    for f in a {
        t += &format!(
            "{:>8.3} {:<48} {:>8} {:>8} {:>6} {:>6} {:>9} {:>7}\n",
            f["t_s"].as_f64().unwrap_or(0.0),
            f["fault"].as_str().unwrap_or(""),
            f["torque_misses_1s_before"].to_string(),
            f["torque_misses_1s_after"].to_string(),
            f["hold_ticks_1s_after"].to_string(),
            f["safe_stop_ticks_1s_after"].to_string(),
            f["frames_rejected_1s_after"].to_string(),
            format!(
                "{}/{}",
                f["frames_recorded_1s_after"],
                f["frames_expected_1s"].as_f64().unwrap_or(0.0)
            )
        );
        if let Some(r) = f["reactions"].as_array() {
            for x in r {
                t += &format!("{:>8} -> {}\n", "", x.as_str().unwrap_or(""));
            }
        }
    }
    t
}
