//! Beyond the paper: a payload outside the bound ρ the robust law was given, and the
//! Slotine–Li parameter update `[controller.adaptation]` (README, "When the bound is wrong").
//! In one process, deterministic, not timed.

mod lyapunov;

use bench::sim::{self, SimRun};
use executive::report::{Derived, Summary};
use model::robot::Theta;
use runtime::scenario::Scenario;

fn shipped(name: &str) -> String {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path).unwrap()
}

fn run(scenario: &Scenario) -> (SimRun, Vec<Derived>, Summary) {
    let r = sim::run(scenario);
    let (d, sum) = sim::analyse(scenario, &r);
    (r, d, sum)
}

fn final_errors(sum: &Summary) -> (f64, f64) {
    let f = &sum.report.final_errors;
    (
        f.position_error_m.unwrap(),
        f.rotation_error_rad.unwrap().to_degrees(),
    )
}

#[test]
fn with_adaptation_the_heavy_payload_converges_and_without_it_the_report_names_the_bound() {
    let s = Scenario::from_toml(&shipped("puma-heavy-payload")).unwrap();
    let (r, _, with) = run(&s);
    let (pos, rot) = final_errors(&with);
    assert!(
        pos < 2e-3 && rot < 0.2,
        "with adaptation: {pos} m, {rot} deg"
    );
    assert!(with.converged);
    let p = with.report.parameters.as_ref().unwrap();
    assert!(p.adaptation && !p.within_rho);
    assert_eq!(p.within_projection, Some(true));
    // θ̂ moved, and is reported (it need not tend to θ: only Yθ̃ along the path is driven out).
    let mass = p.groups.iter().find(|g| g.group == "mass").unwrap();
    assert!(
        mass.distance_final.unwrap() != mass.distance_initial,
        "{mass:?}"
    );
    // Every θ̂ the controller used stayed in its projection box.
    let a = s.arm.as_ref().unwrap().adaptation.unwrap();
    for (k, t) in r.telemetry.iter().enumerate() {
        for i in 0..t.theta_hat.len() {
            assert!(
                a.lower[i] <= t.theta_hat[i] && t.theta_hat[i] <= a.upper[i],
                "tick {k}, component {i}: {} outside [{}, {}]",
                t.theta_hat[i],
                a.lower[i],
                a.upper[i]
            );
        }
    }

    // The robust law alone: it does not converge, and the report says the bound is violated,
    // where and by how much (link 6's mass: 3.018 kg off where ρ allows 0.518).
    let plain = sim::without_adaptation(&s).unwrap();
    let (_, _, without) = run(&plain);
    let (pos, rot) = final_errors(&without);
    assert!(!without.converged, "without adaptation: {pos} m, {rot} deg");
    assert!(pos > 5e-3, "without adaptation: {pos} m, {rot} deg");
    let p = without.report.parameters.as_ref().unwrap();
    assert!(!p.adaptation && !p.within_rho && p.within_projection.is_none());
    let mass = p.groups.iter().find(|g| g.group == "mass").unwrap();
    assert_eq!((mass.outside, mass.worst_at.as_str()), (1, "joint 6 m"));
    assert!((mass.worst_excess - 2.5).abs() < 1e-9, "{mass:?}");
    let text = executive::report::text(&without);
    assert!(text.contains("OUTSIDE theta0 +- rho"), "{text}");
    assert!(
        text.contains("mass 1 of 6 (worst joint 6 m by 2.500e0 kg)"),
        "{text}"
    );
}

#[test]
fn with_adaptation_switched_off_the_run_is_the_robust_law_bit_for_bit() {
    // `enabled = false` and no [controller.adaptation] at all give the same trajectory: the
    // update, off, leaves nothing of itself in the loop.
    let text = shipped("puma-heavy-payload").replace("enabled = true", "enabled = false");
    let off = Scenario::from_toml(&text)
        .unwrap()
        .with_duration(2.0)
        .unwrap();
    let start = text.find("\n[controller.adaptation]\n").unwrap();
    let end = start + text[start..].find("\n[deadlines]").unwrap();
    let absent = Scenario::from_toml(&format!("{}{}", &text[..start], &text[end..]))
        .unwrap()
        .with_duration(2.0)
        .unwrap();
    let (a, b) = (sim::run(&off), sim::run(&absent));
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert!(x == y, "tick {} differs", x.tick);
    }
    // ... and the law ran on θ0 throughout.
    let theta0 = off.arm.as_ref().unwrap().nominal.dynamics.theta();
    assert!(a.telemetry.iter().all(|t| t.theta_hat == theta0));
}

/// The ideal camera (paper-ideal) with a 3 kg payload and the update: W of eq. (45) plus
/// ½θ̃ᵀΓ⁻¹θ̃ follows its derived derivative along the run.
fn ideal_with_adaptation() -> Scenario {
    let text = shipped("paper-ideal").replace(
        "payload_kg = 0.5                              # a point mass at the camera",
        "payload_kg = 3.0",
    );
    assert!(text.contains("payload_kg = 3.0"));
    // ε = 0.5: with the payload's ρ (exact, so about 3 on link 6's mass) and the shipped
    // ε = 0.01, the boundary layer's gain ρ_i/ε_i makes u_s switch sign from tick to tick, and
    // a central difference of W over two ticks of different torques cannot follow an
    // instantaneous Ẇ (the test would measure the chattering, not the derivation).
    let text = text.replace("epsilon = 0.01", "epsilon = 0.5");
    assert!(text.contains("epsilon = 0.5"));
    let text = format!(
        "{text}\n[controller.adaptation]\ngamma = {{ mass = 20.0, first_moment = 2.0, inertia = 0.2 }}\n\
         bounds = {{ mode = \"exact\", factor = 2.0 }}\n"
    );
    Scenario::from_toml(&text).unwrap()
}

#[test]
fn w_dot_of_the_combined_law_follows_its_derivation() {
    // W_a = W + ½θ̃ᵀΓ⁻¹θ̃ (θ̃ = θ̂ − θ, over the adapting components) along the run:
    // Ẇ_a = −xᵀQx − ξᵀF_vξ + (Yᵀξ)ᵀ(θ̃ + u_s) + θ̃ᵀΓ⁻¹θ̂̇, where the update θ̂̇ = −Γ Yᵀξ cancels
    // the θ̃ term wherever the projection does not act (README). θ̂̇ and θ̃ come from the
    // controller's telemetry, W_a from ground truth.
    let s = ideal_with_adaptation();
    let (r, d, _) = run(&s);
    let arm = s.arm.as_ref().unwrap();
    let a = arm.adaptation.unwrap();
    let theta = arm.truth.dynamics.theta();
    let q = lyapunov::Dissipation::of(&s).unwrap();
    let h = s.period_s;
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    // Where the projection does not act the update cancels the θ̃ term; where it holds a
    // component at the box, the term left has the sign that keeps Ẇ_a ≤ −xᵀQx.
    let (mut left, mut update_max) = (0.0f64, 0.0f64);
    let (mut clamped_max, mut clamped_ticks) = (f64::MIN, 0);
    for k in 1000..d.len() - 1 {
        let xi = r.rows[k].xi;
        let (e_c, e_e) = (d[k].e_c, d[k].e_e);
        let xqx = q.xqx(&xi, &e_c, &e_e);
        let tel = &r.telemetry[k];
        let tilde: Theta = tel.theta_hat - theta;
        let robust = tel.y_transpose_xi.dot(&(tilde + tel.u_s));
        // θ̃ᵀΓ⁻¹θ̂̇ by the same central difference as W's (θ̃ averaged over k ± 1).
        let (prev, next) = (&r.telemetry[k - 1].theta_hat, &r.telemetry[k + 1].theta_hat);
        let update: f64 = (0..tilde.len())
            .filter(|&i| a.gamma[i] > 0.0)
            .map(|i| {
                let mid = 0.5 * (next[i] + prev[i]) - theta[i];
                mid * (next[i] - prev[i]) / (2.0 * h) / a.gamma[i]
            })
            .sum();
        let predicted = -xqx - q.friction(&xi) + robust + update;
        let measured = (d[k + 1].w - d[k - 1].w) / (2.0 * h);
        worst = worst.max((measured - predicted).abs());
        scale = scale.max(xqx.abs() + robust.abs() + update.abs());
        let (mut free, mut held) = (0.0f64, 0.0f64);
        let mut mixed = false;
        for i in (0..tilde.len()).filter(|&i| a.gamma[i] > 0.0) {
            let at = |t: f64| {
                if t <= a.lower[i] {
                    -1
                } else if t >= a.upper[i] {
                    1
                } else {
                    0
                }
            };
            let (p, c, n) = (at(prev[i]), at(tel.theta_hat[i]), at(next[i]));
            let mid = 0.5 * (next[i] + prev[i]) - theta[i];
            let term = tel.y_transpose_xi[i] * tilde[i];
            if p == 0 && c == 0 && n == 0 {
                free += term + mid * (next[i] - prev[i]) / (2.0 * h) / a.gamma[i];
            } else if p == c && c == n {
                held += term;
            } else {
                mixed = true;
            }
        }
        if !mixed {
            left = left.max(free.abs());
            if held != 0.0 {
                clamped_max = clamped_max.max(held);
                clamped_ticks += 1;
            }
        }
        update_max = update_max.max(update.abs());
    }
    assert!(
        worst <= 1e-4 * scale,
        "|dW_a/dt - derived| up to {worst:e}, terms up to {scale:e}"
    );
    // The update term is not idle, and it cancels the θ̃ term (to the difference's accuracy).
    assert!(
        update_max > 1e-3 * scale,
        "update term {update_max:e}, terms {scale:e}"
    );
    assert!(
        left <= 1e-2 * update_max,
        "(Yᵀξ)ᵀθ̃ + θ̃ᵀΓ⁻¹θ̂̇ over the free components up to {left:e}, the update term up to {update_max:e}"
    );
    assert!(
        clamped_ticks > 0,
        "the projection never acted: the sign is untested"
    );
    assert!(
        clamped_max <= 1e-12 * update_max,
        "at the box, (Yᵀξ)ᵢθ̃ᵢ summed reaches {clamped_max:e} > 0 ({clamped_ticks} ticks)"
    );
}

#[test]
fn with_adaptation_and_the_ideal_camera_w_never_increases_and_the_run_converges() {
    // Theorem 1 with the update (README): Ẇ_a ≤ −xᵀQx ≤ 0 with θ in the projection box, so
    // W_a (W of eq. 45 plus ½θ̃ᵀΓ⁻¹θ̃) decreases tick after tick, not only outside a ball.
    let s = ideal_with_adaptation().with_duration(16.0).unwrap();
    let (_, d, sum) = run(&s);
    let up: Vec<usize> = (0..d.len() - 1).filter(|&k| d[k + 1].w > d[k].w).collect();
    assert!(
        up.is_empty(),
        "W_a rose on {} ticks, first {:?}",
        up.len(),
        &up[..up.len().min(10)]
    );
    assert_eq!(
        sum.report.parameters.as_ref().unwrap().within_projection,
        Some(true)
    );
    // x → 0 (Barbalat), with no rate: the rotation error keeps shrinking (measured 0.39° at
    // 4 s, 0.27° at 8 s, 0.12° at 16 s), and the position error with it.
    let at = |t: usize| (d[t].position_error, d[t].rotation_error);
    assert!(at(16000).1 < at(8000).1 && at(8000).1 < at(4000).1);
    assert!(at(16000).0 < at(8000).0 && at(8000).0 < at(4000).0);
    let (pos, rot) = final_errors(&sum);
    assert!(pos < 1e-3 && rot < 0.2, "{pos} m, {rot} deg");
}
