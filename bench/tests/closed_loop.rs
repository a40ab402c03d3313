//! The paper reproduced in one process: convergence, Theorem 1's ultimate bound, the
//! Lyapunov function W of eq. (45) and its derivative (47), the passivity identity (28) for
//! the free camera. Deterministic, not timed.

mod lyapunov;

use bench::sim::{self, SimRun};
use executive::report::{Derived, Summary};
use runtime::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(std::path::Path::new(&path)).expect("shipped scenario is valid")
}

fn run(scenario: &Scenario) -> (SimRun, Vec<Derived>, Summary) {
    let r = sim::run(scenario);
    let (d, sum) = sim::analyse(scenario, &r);
    (r, d, sum)
}

fn f(sum: &Summary, a: &str, b: &str) -> f64 {
    sum.json[a][b]
        .as_f64()
        .unwrap_or_else(|| panic!("{a}.{b} missing in {}", sum.json))
}

/// Theorem 1's ω and λ_min(Q) from the paper, computed here from the scenario's gains and
/// not by the report's code: Q = diag(K_ξ, K) of eq. (47), K = diag(Bᵀ(p_d) K_c B(p_d), K_e)
/// with B(p_d) = [I 0; p̂_d I] (−B is ν's block in eq. (25)), λ_min(Q) from a symmetric
/// eigen-decomposition of the whole matrix, ω of eq. (53) with every component in the sum (the
/// largest r of eq. (52)).
fn omega_from_the_paper(s: &Scenario) -> (f64, f64) {
    use nalgebra::DMatrix;
    let arm = s.arm.as_ref().expect("an arm");
    let n = arm.nominal.dof();
    let p = s.goal.p;
    let mut b = DMatrix::<f64>::identity(6, 6);
    let hat = [[0.0, -p.z, p.y], [p.z, 0.0, -p.x], [-p.y, p.x, 0.0]];
    for (i, row) in hat.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            b[(3 + i, j)] = *v;
        }
    }
    let kc = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(
        &s.spec.controller.k_c,
    ));
    let k_c_block = b.transpose() * kc * &b;
    let mut q = DMatrix::<f64>::zeros(n + 12, n + 12);
    for j in 0..n {
        q[(j, j)] = arm.k_xi[j];
    }
    q.view_mut((n, n), (6, 6)).copy_from(&k_c_block);
    for i in 0..6 {
        q[(n + 6 + i, n + 6 + i)] = s.spec.observer.k_e[i];
    }
    let lambda = q.symmetric_eigen().eigenvalues.min();
    let sum: f64 = (0..arm.rho.len())
        .map(|i| arm.epsilon[i] * arm.rho[i])
        .sum();
    ((sum / (4.0 * lambda)).sqrt(), lambda)
}

/// Theorem 1 over a run, from its rows: the largest ‖x‖ over the ultimate window (the last
/// quarter of the ticks) and the ticks outside the ball of radius ω at which W rose.
fn theorem_1_of(d: &[Derived], omega: f64) -> (f64, usize, usize) {
    let from = d.len() * 3 / 4;
    let tail = d[from..].iter().map(|x| x.norm_x).fold(0.0, f64::max);
    let outside = d.iter().filter(|x| x.norm_x > omega).count();
    let rises = d
        .windows(2)
        .filter(|w| w[0].norm_x > omega && w[1].w > w[0].w)
        .count();
    (tail, outside, rises)
}

#[test]
fn paper_ideal_converges_and_theorem_1_holds() {
    let s = scenario("paper-ideal");
    let (_, d, sum) = run(&s);
    let pos = f(&sum, "final", "position_error_m");
    let rot = f(&sum, "final", "rotation_error_rad");
    assert!(pos < 1e-3, "position error {pos} m");
    assert!(rot < 0.1f64.to_radians(), "rotation error {rot} rad");
    // ‖x‖ from ground truth ends inside ω, with no tolerance added.
    let omega = f(&sum, "uub", "omega");
    let tail = f(&sum, "uub", "norm_x_max_after_settle");
    assert!(
        tail <= omega,
        "max |x| {tail} over the window exceeds omega {omega}"
    );
    assert!(sum.json["uub"]["settle_time_s"].is_number());
    // The same, computed here: ω from the gains, and the run's ‖x‖ and W from its rows.
    // Pinned for paper-ideal: λ_min(Q) as numpy's eigvalsh gives it for the same Q (built from
    // the file's K_ξ, K_c, K_e and p_d), and ω as it stands (a change of any gain, ε or ρ
    // moves it).
    let (mine, lambda) = omega_from_the_paper(&s);
    assert!(
        (lambda - 1.008_117_658_368_865_8).abs() < 1e-12,
        "λ_min(Q) {lambda}"
    );
    assert!((mine - 0.135_797_732_925_9).abs() < 1e-12, "ω {mine}");
    assert!(
        (mine - omega).abs() <= 1e-12 * omega,
        "ω {mine} here, {omega} reported"
    );
    assert!((f(&sum, "uub", "lambda_min_q") - lambda).abs() <= 1e-12 * lambda);
    let (my_tail, my_outside, rises) = theorem_1_of(&d, mine);
    assert!(
        my_tail <= mine,
        "max |x| {my_tail} over the last quarter, ω {mine}"
    );
    assert!(my_outside > 10, "{my_outside} ticks outside the ball");
    assert_eq!(rises, 0, "W rose on {rises} ticks outside the ball");
    // W decreases at every tick where ‖x‖ is outside the ball, and there are such ticks.
    let outside = sum.json["uub"]["ticks_outside_ball"].as_u64().unwrap();
    assert!(
        outside > 10,
        "the run should start outside the ball ({outside} ticks)"
    );
    assert_eq!(
        sum.json["uub"]["w_not_decreasing_outside_ball"].as_u64(),
        Some(0)
    );
    assert!(d[0].norm_x > omega);
    // The bound alone does not tell the robust law from the nominal one: the nominal law (38)
    // under the same uncertainty also ends inside ω. What u_s adds is the error: without it
    // the run ends outside the 1 mm / 0.1° bound asserted above.
    let nominal = sim::without_robust_term(&s).expect("robust term is on in the scenario");
    let (_, _, plain) = run(&nominal);
    assert!(f(&plain, "uub", "norm_x_max_after_settle") <= omega);
    let plain_pos = f(&plain, "final", "position_error_m");
    let plain_rot = f(&plain, "final", "rotation_error_rad");
    assert!(
        plain_pos > 1e-3 && plain_rot > 0.1f64.to_radians(),
        "without u_s: {plain_pos} m, {plain_rot} rad"
    );
}

#[test]
fn w_dot_follows_eq_47() {
    // Ẇ = −xᵀQx − ξᵀF_vξ + (Yᵀξ)ᵀ(θ̃ + u_s): eq. (47) plus the dissipation of the viscous
    // friction the paper leaves out (θ carries it, so it is exact in θ0 and cancels in θ̃ but
    // leaves F_v ξ in the error dynamics). Checked by a central difference of W from ground
    // truth, once the estimate has converged (y = e_e, e_c on the estimate = e_c true).
    w_dot_follows_eq_47_in("paper-ideal");
}

#[test]
fn w_dot_follows_eq_47_for_the_ur5_but_not_the_sampled_panda() {
    w_dot_follows_eq_47_in("ur5-ideal");
    // Not the Panda: its null-space term is checked in the controller (q̈_r against a finite
    // difference of q̇_r): here, at ε = 0.01, its light wrist chatters at 500 Hz, a property of
    // the sampled loop that eq. (47), continuous, does not describe (README).
}

fn w_dot_follows_eq_47_in(name: &str) {
    w_dot_follows_eq_47_of(name, &scenario(name));
}

fn w_dot_follows_eq_47_of(name: &str, scenario: &Scenario) {
    let scenario = scenario.clone();
    let (r, d, _) = run(&scenario);
    let arm = scenario.arm.as_ref().unwrap();
    let theta_tilde = arm.nominal.dynamics.theta() - arm.truth.dynamics.theta();
    let q = lyapunov::Dissipation::of(&scenario).unwrap();
    let h = scenario.period_s;
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    for k in 1000..d.len() - 1 {
        let xi = r.rows[k].xi;
        let e_c = d[k].e_c;
        let e_e = d[k].e_e;
        let xqx = q.xqx(&xi, &e_c, &e_e);
        let tel = &r.telemetry[k];
        let robust: f64 = tel.y_transpose_xi.dot(&(theta_tilde + tel.u_s));
        let predicted = -xqx - q.friction(&xi) + robust;
        let measured = (d[k + 1].w - d[k - 1].w) / (2.0 * h);
        worst = worst.max((measured - predicted).abs());
        scale = scale.max(xqx.abs() + robust.abs());
    }
    // Measured: agreement to ~5e-5 of the terms' size (the central difference over the held
    // torque limits it). With eq. (44)'s printed sign, −J_bᵀB(p_d)e_c, the cross terms do not
    // cancel and the mismatch is ~20 % of the terms: the check tells the two apart.
    assert!(
        worst <= 1e-4 * scale,
        "{name}: |dW/dt - eq. 47| up to {worst:e}, terms up to {scale:e}"
    );
}

/// The arms from their URDFs (robots/): the realistic set-ups converge as the Puma's does;
/// in the ideal-camera variants ‖x‖ ends inside Theorem 1's ω and W decreases at every tick
/// outside the ball.
#[test]
fn the_ur5_and_the_panda_converge_and_theorem_1_holds_in_their_ideal_variants() {
    for name in ["ur5-eye-in-hand", "panda-eye-in-hand"] {
        let s = scenario(name);
        let (_, _, sum) = run(&s);
        let pos = f(&sum, "final", "position_error_m");
        let rot = f(&sum, "final", "rotation_error_rad");
        assert!(
            pos < 2e-3 && rot < 0.2f64.to_radians() && sum.converged,
            "{name}: {pos} m, {rot} rad"
        );
    }
    for (name, joints) in [("ur5-ideal", 6), ("panda-ideal", 7)] {
        let s = scenario(name);
        assert_eq!(s.dof(), joints, "{name}");
        let (_, d, sum) = run(&s);
        let omega = f(&sum, "uub", "omega");
        let tail = f(&sum, "uub", "norm_x_max_after_settle");
        assert!(
            tail <= omega,
            "{name}: max |x| {tail} over the window, omega {omega}"
        );
        assert!(d[0].norm_x > omega, "{name}: starts inside the ball");
        assert!(sum.json["uub"]["ticks_outside_ball"].as_u64().unwrap() > 10);
        assert_eq!(
            sum.json["uub"]["w_not_decreasing_outside_ball"].as_u64(),
            Some(0),
            "{name}"
        );
        assert!(sum.converged, "{name}");
        // Again from the gains and the rows, not the report's code (7 joints: Q is 19 × 19).
        let (mine, _) = omega_from_the_paper(&s);
        assert!(
            (mine - omega).abs() <= 1e-12 * omega,
            "{name}: ω {mine}, {omega} reported"
        );
        let (my_tail, outside, rises) = theorem_1_of(&d, mine);
        assert!(my_tail <= mine, "{name}: max |x| {my_tail}, ω {mine}");
        assert!(outside > 10, "{name}: {outside} ticks outside the ball");
        assert_eq!(rises, 0, "{name}: W rose on {rises} ticks outside the ball");
    }
}

#[test]
fn puma_eye_in_hand_converges() {
    let s = scenario("puma-eye-in-hand");
    let (_, _, sum) = run(&s);
    let pos = f(&sum, "final", "position_error_m");
    let rot = f(&sum, "final", "rotation_error_rad");
    assert!(pos < 2e-3, "position error {pos} m");
    assert!(rot < 0.2f64.to_radians(), "rotation error {rot} rad");
    assert!(sum.converged);
}

#[test]
fn robust_term_off_reports_the_ultimate_error_and_the_robust_term_helps() {
    let s = scenario("puma-eye-in-hand");
    let nominal = sim::without_robust_term(&s).expect("robust term is on in the scenario");
    let (_, _, robust) = run(&s);
    let (_, _, plain) = run(&nominal);
    let with = f(&robust, "final", "position_error_m");
    let without = f(&plain, "final", "position_error_m");
    assert!(without.is_finite() && without > 0.0);
    // Measured, not assumed: with the same uncertainty the nominal law (38) ends farther away,
    // by the factors the README gives (about 38 in position, 16 in rotation).
    assert!(without > with, "robust {with} m vs nominal {without} m");
    assert!(
        without > 20.0 * with,
        "robust {with} m vs nominal {without} m"
    );
    let rot_with = f(&robust, "final", "rotation_error_rad");
    let rot_without = f(&plain, "final", "rotation_error_rad");
    assert!(
        rot_without > 8.0 * rot_with,
        "robust {rot_with} rad vs nominal {rot_without} rad"
    );
}

#[test]
fn free_camera_is_passive_and_converges() {
    let s = scenario("free-camera");
    let (_, d, sum) = run(&s);
    let dv = f(&sum, "passivity", "delta_v");
    let integral = f(&sum, "passivity", "integral_u_nu");
    let residual = f(&sum, "passivity", "max_abs_residual");
    assert!(dv < 0.0 && integral < 0.0);
    // V(t) − V(0) = ∫ uᵀν along the whole run, to the trapezoid rule's accuracy.
    assert!(
        residual <= 1e-6 * dv.abs(),
        "residual {residual:e} vs |ΔV| {:e}",
        dv.abs()
    );
    assert!(sum.converged);
    // V̇ = −eᵀKe ≤ 0 with y = e_e: V never increases by more than rounding.
    for k in 0..d.len() - 1 {
        assert!(d[k + 1].v <= d[k].v + 1e-15, "V increased at tick {k}");
    }
}

#[test]
fn the_report_is_built_from_its_types_and_reads_back_into_them() {
    for name in ["paper-ideal", "free-camera"] {
        let s = scenario(name).with_duration(1.0).unwrap();
        let (_, _, sum) = run(&s);
        let back: executive::report::schema::RunReport =
            serde_json::from_value(sum.json.clone()).expect(name);
        assert_eq!(back, sum.report, "{name}");
        // The Puma has Theorem 1's check and no passivity check; the free camera the reverse.
        assert_eq!(back.uub.is_some(), name == "paper-ideal", "{name}");
        assert_eq!(back.passivity.is_some(), name == "free-camera", "{name}");
        assert_eq!(back.converged, sum.converged, "{name}");
    }
}

#[test]
fn runs_are_bit_for_bit_repeatable() {
    let s = scenario("puma-eye-in-hand");
    let a = sim::run(&s);
    let b = sim::run(&s);
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert!(x == y, "tick {} differs", x.tick);
    }
}

#[test]
fn nominal_runs_reject_no_frame_and_stay_well_inside_the_residual_limit() {
    // The outlier check must not touch a nominal run: the largest residual RMS stays far
    // below the limit.
    for name in ["paper-ideal", "puma-eye-in-hand", "free-camera"] {
        let s = scenario(name);
        let r = sim::run(&s);
        assert_eq!(r.facts.frames_rejected, 0, "{name}");
        let limit = s.spec.observer.max_residual_px;
        assert!(
            r.max_residual_px < 0.5 * limit,
            "{name}: residual {} px vs limit {limit}",
            r.max_residual_px
        );
    }
}
