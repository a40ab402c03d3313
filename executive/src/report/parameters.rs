//! The parameters against the bounds the controller was given: the robust law's assumption
//! |θ − θ0| ≤ ρ (eq. 35), judged with the plant's true θ, and with `[controller.adaptation]`
//! whether θ lies in the projection box and how far θ̂ ended from θ, per parameter group.

use super::schema::{GroupBound, ParameterCheck};
use model::robot::{NP, PARAM_GROUPS, PARAMS_PER_JOINT, Theta, distances, param_group};
use runtime::scenario::{Arm, Scenario};

/// The names of a joint's 12 parameters, in θ's layout.
pub const NAMES: [&str; PARAMS_PER_JOINT] = [
    "m", "m c_x", "m c_y", "m c_z", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz", "armature", "viscous",
];

/// The unit of a group's parameters.
pub fn unit(group: &str) -> &'static str {
    match group {
        "mass" => "kg",
        "first_moment" => "kg m",
        "inertia" | "armature" => "kg m^2",
        "viscous" => "N m s/rad",
        _ => "",
    }
}

/// Rounding's share of a comparison at the bound: a truth built as θ0 (1 ± s) against a box
/// of s |θ0| lies on the box mathematically, and a few ulps either side in floating point.
const ROUNDING: f64 = 1e-9;

fn slack(theta0: f64, width: f64) -> f64 {
    ROUNDING * (theta0.abs() + width.abs())
}

/// The components of group `g` for an arm of `n` joints (the padding's are not parameters).
fn in_group(g: usize, n: usize) -> impl Iterator<Item = usize> {
    (0..PARAMS_PER_JOINT * n).filter(move |&i| param_group(i) == g)
}

/// "joint j, name" of component i.
fn component(i: usize) -> String {
    format!(
        "joint {} {}",
        i / PARAMS_PER_JOINT + 1,
        NAMES[i % PARAMS_PER_JOINT]
    )
}

/// ½ θ̃ᵀ Γ⁻¹ θ̃ over the components that adapt (Γ_i > 0), θ̃ = θ̂ − θ: the parameter term of
/// the storage function with adaptation. 0 without adaptation (θ̂ = θ0 is not a state then).
pub fn storage_term(scenario: &Scenario, theta_hat: &[f64]) -> f64 {
    let Some(arm) = &scenario.arm else { return 0.0 };
    let Some(a) = &arm.adaptation else {
        return 0.0;
    };
    let theta = arm.truth.dynamics.theta();
    (0..NP)
        .filter(|&i| a.gamma[i] > 0.0)
        .map(|i| 0.5 * (theta_hat[i] - theta[i]).powi(2) / a.gamma[i])
        .sum()
}

/// The check of a Puma scenario, with the controller's last θ̂ if the run reported one.
pub fn check(scenario: &Scenario, theta_hat: Option<&Theta>) -> Option<ParameterCheck> {
    let arm = scenario.arm.as_ref()?;
    let theta = arm.truth.dynamics.theta();
    let theta0 = arm.nominal.dynamics.theta();
    let initial = distances(theta0.as_slice(), &theta);
    let end = theta_hat.map(|t| distances(t.as_slice(), &theta));
    let groups: Vec<GroupBound> = (0..PARAM_GROUPS.len())
        .map(|g| GroupBound {
            distance_initial: initial[g],
            distance_final: end.map(|d| d[g]),
            ..bound(arm, g, &theta, &theta0)
        })
        .collect();
    let within_projection = arm.adaptation.as_ref().map(|a| {
        (0..NP).all(|i| {
            let tol = slack(theta0[i], a.upper[i] - a.lower[i]);
            a.lower[i] - tol <= theta[i] && theta[i] <= a.upper[i] + tol
        })
    });
    Some(ParameterCheck {
        within_rho: groups.iter().all(|g| g.outside == 0),
        adaptation: arm.adaptation.is_some(),
        within_projection,
        groups,
    })
}

/// Group `g` against ρ (its distances are the caller's).
fn bound(arm: &Arm, g: usize, theta: &Theta, theta0: &Theta) -> GroupBound {
    let (mut outside, mut worst, mut at) = (0, f64::NEG_INFINITY, String::new());
    let mut components = 0;
    for i in in_group(g, arm.nominal.dof()) {
        components += 1;
        let excess = (theta[i] - theta0[i]).abs() - arm.rho[i];
        if excess > slack(theta0[i], arm.rho[i]) {
            outside += 1;
        }
        if excess > worst {
            worst = excess;
            at = component(i);
        }
    }
    GroupBound {
        group: PARAM_GROUPS[g].to_string(),
        components,
        outside,
        worst_excess: worst,
        worst_at: at,
        distance_initial: 0.0,
        distance_final: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(extra: &str, payload: f64) -> Scenario {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/puma-eye-in-hand.toml"
        );
        let text = std::fs::read_to_string(path).unwrap().replace(
            "payload_kg = 0.5                              # a point mass at the camera",
            &format!("payload_kg = {payload}"),
        );
        Scenario::from_toml(&format!("{text}\n{extra}")).unwrap()
    }

    #[test]
    fn a_payload_the_box_allows_is_inside_and_a_heavier_one_is_not() {
        let c = check(&scenario("", 0.5), None).unwrap();
        assert!(c.within_rho, "{c:?}");
        assert_eq!(c.within_projection, None);
        // 3 kg where the box allows 0.5: link 6's mass and first moments are outside, by
        // the 2.5 kg more than ±20 % of its 0.09 kg covers at most.
        let c = check(&scenario("", 3.0), None).unwrap();
        assert!(!c.within_rho);
        let mass = &c.groups[0];
        assert_eq!((mass.group.as_str(), mass.outside), ("mass", 1), "{mass:?}");
        assert_eq!(mass.worst_at, "joint 6 m");
        assert!(
            (mass.worst_excess - 2.5).abs() < 1e-9,
            "{}",
            mass.worst_excess
        );
        assert!(c.groups[1].outside > 0, "first moments: {:?}", c.groups[1]);
        // Armature and viscous friction are exact in the truth: no distance, no excess.
        for g in &c.groups[3..] {
            assert_eq!((g.outside, g.distance_initial), (0, 0.0), "{g:?}");
        }
    }

    #[test]
    fn the_storage_term_is_zero_at_the_truth_and_without_adaptation() {
        let plain = scenario("", 3.0);
        let arm = plain.arm.as_ref().unwrap();
        assert_eq!(
            storage_term(&plain, arm.nominal.dynamics.theta().as_slice()),
            0.0
        );
        let adaptive = scenario(
            "[controller.adaptation]\ngamma = { mass = 2.0, first_moment = 0.5, inertia = 0.1 }\nbounds = { mode = \"box\", mass_scale = 0.5, payload_kg = 5.0 }\n",
            3.0,
        );
        let arm = adaptive.arm.as_ref().unwrap();
        let theta = arm.truth.dynamics.theta();
        assert_eq!(storage_term(&adaptive, theta.as_slice()), 0.0);
        // θ̂ = θ0: ½ Σ θ̃²/γ over the adapting components, of which link 6's mass alone is
        // off by 3.018 kg (the payload and +20 % of its 0.09 kg).
        let t0 = arm.nominal.dynamics.theta();
        assert!(storage_term(&adaptive, t0.as_slice()) >= 0.5 * 3.018f64.powi(2) / 2.0);
        let c = check(&adaptive, Some(&theta)).unwrap();
        assert_eq!(c.within_projection, Some(true));
        assert!(c.groups.iter().all(|g| g.distance_final == Some(0.0)));
    }
}
