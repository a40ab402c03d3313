//! `executive check`: what a scenario will run, in words: the plant, robot, camera, observer,
//! controller, deadlines, outputs, supervision and faults, with the figures derived from them.

use crate::report;
use crate::supervisor::disk::{DiskUse, mb};
use runtime::scenario::{RhoSpec, Scenario};

/// The scenario as `executive check` prints it.
pub fn describe(scenario: &Scenario) -> String {
    let sp = &scenario.spec;
    let mut t = format!("scenario `{}`: {}\n", sp.name, sp.description);
    t += &format!(
        "  plant: {:?}, {} periods of {} us ({} s, states at ticks 0..={}), {} RK4 substep(s){}\n",
        sp.plant.kind,
        scenario.ticks,
        sp.plant.period_us,
        sp.duration_s,
        scenario.ticks,
        scenario.substeps,
        if sp.plant.substeps == runtime::scenario::Substeps::Auto {
            format!(
                " (\"auto\": the fewest that keep the fastest damping mode's lambda*h/substeps at or below {})",
                runtime::scenario::stability::AUTO_STEP
            )
        } else {
            String::new()
        }
    );
    if let Some(a) = &scenario.arm {
        t += &describe_arm(scenario, a);
    }
    t += &format!(
        "  camera: {} Hz, latency {} s ({} ticks), noise {} px, {} points\n",
        sp.camera.rate_hz,
        sp.camera.latency_s,
        scenario.latency_ticks(),
        sp.camera.noise_px,
        scenario.target.len()
    );
    t += &describe_views(scenario);
    t += &format!(
        "  observer: velocity {:?}, K_e {:?}\n",
        sp.observer.velocity_input, sp.observer.k_e
    );
    t += &describe_controller(scenario);
    t += &format!(
        "  deadlines: torque {} us, vision {} us, estimate {} us; safe stop after {} misses, budget {}\n",
        sp.deadlines.torque_us,
        sp.deadlines.vision_us,
        sp.deadlines.estimate_us,
        sp.deadlines.safe_stop_after,
        sp.deadlines.miss_budget
    );
    let du = DiskUse::of(scenario);
    let out = &sp.output;
    t += &format!(
        "  output: run log about {} in all, in files of {} MiB, {}; trajectory.csv {} rows, about {}; at most {} on disk\n",
        mb(du.log_total),
        out.log_file_mb,
        if out.log_keep_files == 0 {
            "all kept".to_string()
        } else {
            format!(
                "the newest {} kept (at most {})",
                out.log_keep_files,
                mb(du.log_kept)
            )
        },
        report::trajectory_rows(scenario),
        mb(du.csv),
        mb(du.needed())
    );
    let sv = &sp.supervision;
    t += &format!(
        "  supervision: on failure {}, at most {} restarts, heartbeat timeout {} ms, hung after {} ms, stop hold {} ms\n",
        sv.on_failure, sv.max_restarts, sv.heartbeat_timeout_ms, sv.hung_after_ms, sv.stop_hold_ms
    );
    t += &describe_faults(scenario);
    t
}

/// The controller, the parameter update, the parameters against their bounds, Theorem 1.
fn describe_controller(scenario: &Scenario) -> String {
    let sp = &scenario.spec;
    let mut t = String::new();
    if let Some(a) = &scenario.arm {
        t += &format!(
            "  controller: K_c {:?}, K_xi {:?}, robust {}, epsilon {}, sum rho {:.3}\n",
            sp.controller.k_c,
            a.k_xi.as_slice(),
            a.robust,
            a.epsilon[0],
            a.rho.sum()
        );
    }
    if let (Some(spec), true) = (
        &sp.controller.adaptation,
        scenario
            .arm
            .as_ref()
            .is_some_and(|a| a.adaptation.is_some()),
    ) {
        let g = &spec.gamma;
        let bounds = match spec.bounds {
            RhoSpec::Exact { factor } => format!("{factor} x |theta0 - theta|"),
            RhoSpec::Box {
                mass_scale,
                payload_kg,
            } => format!("a box of mass scale {mass_scale} and a payload up to {payload_kg} kg"),
        };
        t += &format!(
            "  adaptation: on, gamma mass {}, first moments {}, inertia {}, armature {}, viscous {}; theta_hat kept in theta0 +- {bounds}\n",
            g.mass, g.first_moment, g.inertia, g.armature, g.viscous
        );
    } else if sp.controller.adaptation.is_some() {
        t += "  adaptation: off (enabled = false): the robust law on theta0\n";
    }
    if let Some(p) = report::parameters::check(scenario, None) {
        t += &format!(
            "  parameters: the true theta is {} theta0 +- rho{}\n",
            if p.within_rho { "inside" } else { "OUTSIDE" },
            match p.within_projection {
                Some(true) => "; inside the adaptation's box",
                Some(false) => "; OUTSIDE the adaptation's box (the update's guarantee needs it)",
                None => "",
            }
        );
    }
    if let Some((omega, lam)) = report::uub_radius(scenario) {
        t += &format!("  Theorem 1: omega = {omega:.4e} (lambda_min(Q) = {lam:.4})\n");
    }
    t
}

/// The faults in the file, each at its tick.
fn describe_faults(scenario: &Scenario) -> String {
    let sp = &scenario.spec;
    let mut t = String::new();
    if sp.faults.is_empty() {
        t += "  faults: none\n";
    }
    for f in &sp.faults {
        let what = f.describe();
        t += &format!(
            "  fault: {} at {} s (tick {}): {what}\n",
            f.kind.name(),
            f.at_s,
            f.tick(scenario.period_s)
        );
    }
    t
}

/// The robot: its joints, and how the 1 kHz loop and gravity judge it (see
/// `runtime::scenario::stability`).
fn describe_arm(scenario: &Scenario, a: &runtime::scenario::Arm) -> String {
    let sp = &scenario.spec;
    let mut t = String::new();
    let urdf = sp.plant.urdf.as_ref().map_or(String::new(), |u| {
        format!(
            " from {} ({} to {})",
            u.path.display(),
            u.base_link,
            u.tip_link
        )
    });
    t += &format!(
        "  robot: {}, {} joints{urdf}: {}\n",
        a.name,
        a.nominal.dof(),
        a.joint_names.join(", ")
    );
    if let Ok(st) = runtime::scenario::stability::of(a, scenario.period_s, scenario.substeps) {
        let mode = if st.damping_rate > 0.0 {
            format!(
                "fastest damping mode {:.1} 1/s (mostly {})",
                st.damping_rate,
                a.joint_names
                    .get(st.damping_joint)
                    .map_or("?", String::as_str)
            )
        } else {
            "no viscous damping".to_string()
        };
        t += &format!(
            "  loop: {mode}: RK4 step {:.3} against its bound {} ({} substep(s) needed); a held damping torque scales per tick by {:.3} with K_xi, {:.3} with the hold damping (below 1 is stable)\n",
            st.rk4_step,
            runtime::scenario::stability::RK4_REAL_BOUND,
            st.substeps_needed,
            st.track_radius,
            st.hold_radius
        );
        t += &format!(
            "  gravity at the initial posture: at most {:.0} % of a joint's torque limit ({})\n",
            st.gravity_share * 100.0,
            a.joint_names
                .get(st.gravity_joint)
                .map_or("?", String::as_str)
        );
    }
    t
}

/// The target as the camera sees it at the start (the true pose at q0) and at the goal g_d:
/// the camera's place in the world, the points' depths and where they fall in the image.
fn describe_views(scenario: &Scenario) -> String {
    let c = &scenario.initial_camera.p;
    let mut t = format!(
        "  camera at the start: at [{:.3}, {:.3}, {:.3}] m in the world\n",
        c.x, c.y, c.z
    );
    for (when, g) in [
        ("start", scenario.initial_relative_pose()),
        ("goal", scenario.goal),
    ] {
        let v = View::of(scenario, &g);
        t += &format!(
            "  target at the {when}: {:.3} to {:.3} m in front, {} of {} points in the image, u {:.0}..{:.0} px, v {:.0}..{:.0} px (the image is {:.0} x {:.0})\n",
            v.depth.0,
            v.depth.1,
            v.visible,
            scenario.target.len(),
            v.u.0,
            v.u.1,
            v.v.0,
            v.v.1,
            scenario.intrinsics.width(),
            scenario.intrinsics.height()
        );
    }
    t
}

/// Where the target's points fall for the relative pose `g`.
struct View {
    depth: (f64, f64),
    visible: usize,
    u: (f64, f64),
    v: (f64, f64),
    points: Vec<(f64, f64)>,
}

impl View {
    fn of(scenario: &Scenario, g: &model::se3::RigidMotion) -> Self {
        let target = &scenario.target;
        let f = model::camera::project(&scenario.intrinsics, g, target);
        let span = |xs: &mut dyn Iterator<Item = f64>| {
            xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
        };
        let depth = span(&mut (0..target.len()).map(|i| g.act(&target.points()[i]).z));
        let points: Vec<(f64, f64)> = (0..target.len())
            .filter(|&i| f.is_valid(i))
            .map(|i| (f.f[i].x, f.f[i].y))
            .collect();
        Self {
            depth,
            visible: points.len(),
            u: span(&mut points.iter().map(|p| p.0)),
            v: span(&mut points.iter().map(|p| p.1)),
            points,
        }
    }
}

/// `executive check --views FILE`: the target's points in the image at the start and at the
/// goal, within the image's border (SVG).
pub fn views_svg(scenario: &Scenario) -> String {
    let start = View::of(scenario, &scenario.initial_relative_pose());
    let goal = View::of(scenario, &scenario.goal);
    let xy = |v: &View| -> (Vec<f64>, Vec<f64>) { v.points.iter().copied().unzip() };
    let ((su, sv), (gu, gv)) = (xy(&start), xy(&goal));
    let (w, h) = (scenario.intrinsics.width(), scenario.intrinsics.height());
    let border = ([0.0, w, w, 0.0, 0.0], [0.0, 0.0, h, h, 0.0]);
    let series = [
        crate::svg::Series::line("image border", &border.0, &border.1),
        crate::svg::Series {
            label: "target at the start",
            x: &su,
            y: &sv,
            points: true,
        },
        crate::svg::Series {
            label: "target at the goal",
            x: &gu,
            y: &gv,
            points: true,
        },
    ];
    crate::svg::Plot {
        title: "The target in the image: at the start and at the goal",
        x_label: "u (px)",
        y_label: "v (px)",
        log_y: false,
        invert_y: true,
        x_range: Some((-0.05 * w, 1.05 * w)),
        y_range: Some((-0.05 * h, 1.05 * h)),
        hlines: vec![],
    }
    .render(&series)
}
