//! Losing the camera for seconds: every frame dropped for D s on the three eye-in-hand arms,
//! in one process (the code a lockstep run executes, in the same order). Never a joint limit;
//! the pose error moves by a few millimetres at most while the arm holds; after the loss the
//! run converges, or, past the stop time, ends in the plant's safe stop. The report names each
//! loss. A target moved while hidden is found again by re-initialising the estimate from a
//! frame; a burst of outliers is not taken for one.

use bench::sim;
use executive::report::{Derived, Row, Summary};
use runtime::contract::{VisionState, flags};
use runtime::faults::FaultSpec;
use runtime::scenario::Scenario;

fn scenario(name: &str, duration_s: f64, faults: &[&str]) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let s = Scenario::load(std::path::Path::new(&path)).expect("shipped scenario is valid");
    let mut spec = s.spec.clone();
    spec.duration_s = duration_s;
    for f in faults {
        spec.faults.push(FaultSpec::parse(f).unwrap());
    }
    Scenario::validate(spec).expect("the variant is valid")
}

struct Ran {
    rows: Vec<Row>,
    derived: Vec<Derived>,
    summary: Summary,
}

fn run(scenario: &Scenario) -> Ran {
    let r = sim::run(scenario);
    let (derived, summary) = sim::analyse(scenario, &r);
    Ran {
        rows: r.rows,
        derived,
        summary,
    }
}

/// The largest growth of the true position error, over its value when the loss began, from
/// the start of the loss to `until_s`.
fn growth(r: &Ran, from_s: f64, until_s: f64, h: f64) -> f64 {
    let (a, b) = (
        (from_s / h) as usize,
        ((until_s / h) as usize).min(r.rows.len() - 1),
    );
    let at_start = r.derived[a].position_error;
    r.derived[a..=b]
        .iter()
        .map(|d| d.position_error - at_start)
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn a_loss_of_any_length_never_reaches_a_joint_limit_and_ends_converged_or_in_the_safe_stop() {
    for arm in ["puma-eye-in-hand", "ur5-eye-in-hand", "panda-eye-in-hand"] {
        for d in [0.5, 2.0, 5.0, 10.0] {
            let fault = format!("drop-frames@2:{d}");
            let s = scenario(arm, 20.0, &[&fault]);
            let h = s.period_s;
            let v = &s.spec.vision;
            let tag = format!("{arm} {fault}");
            let r = run(&s);
            let at_limit = r
                .rows
                .iter()
                .filter(|row| row.flags & flags::JOINT_LIMIT != 0)
                .count();
            assert_eq!(at_limit, 0, "{tag}: ticks at a joint limit");
            let j = &r.summary.report.vision;
            assert_eq!(j.joint_limits.joint_limit_ticks, 0, "{tag}");
            // The report names the loss: one episode, from the last frame before 2 s.
            assert_eq!(j.losses, 1, "{tag}: {j:?}");
            assert_eq!(j.episodes.len(), 1, "{tag}: {j:?}");
            let e = &j.episodes[0];
            assert_eq!(e.kind, "loss", "{tag}");
            assert!(
                e.last_frame_s <= 2.0 && e.last_frame_s > 2.0 - 2.0 / s.spec.camera.rate_hz,
                "{tag}: {e:?}"
            );
            let lost = e.lost_s.expect("the loss is declared");
            assert!(
                (lost - e.last_frame_s - v.lost_after_s).abs() < 2.5 * h,
                "{tag}: {e:?}"
            );
            assert!(!e.reinitialised, "{tag}: {e:?}");
            let stop_at = lost + v.safe_stop_after_s;
            if 2.0 + d < stop_at {
                // Vision came back before the stop time: the loop converges.
                let back = e.back_s.expect("frames come back");
                assert!(back >= 2.0 + d && back < 2.0 + d + 0.1, "{tag}: {e:?}");
                assert!(e.settled_s.is_some(), "{tag}: {e:?}");
                assert_eq!(e.safe_stop_s, None, "{tag}");
                assert!(!r.summary.report.safe_stop, "{tag}");
                assert!(r.summary.converged, "{tag}: {}", r.summary.json["final"]);
                let g = growth(&r, 2.0, e.settled_s.unwrap_or(20.0), h);
                assert!(g < 0.005, "{tag}: the pose error grew by {g} m");
            } else {
                // The hold outlasts the stop time: the plant's safe stop, on time.
                let at = e.safe_stop_s.expect("the safe stop is named");
                assert!((at - stop_at).abs() < 2.5 * h, "{tag}: {e:?} vs {stop_at}");
                assert!(r.summary.report.safe_stop, "{tag}");
                let g = growth(&r, 2.0, 20.0, h);
                assert!(g < 0.005, "{tag}: the pose error grew by {g} m");
            }
            // The rows carry the state: lost over the loss, tracking at the end (or lost).
            let tick = |t: f64| (t / h).round() as usize;
            assert_eq!(
                r.rows[tick(lost) + 5].vision,
                VisionState::Lost.code() as u8,
                "{tag}"
            );
        }
    }
}

#[test]
fn a_target_moved_while_hidden_is_found_again_from_a_frame() {
    // Hidden from 2 s to 5 s; at 3 s it is moved 3 cm and turned by 150 degrees, so the
    // first frames back are far from where the estimate expects it.
    let s = scenario(
        "puma-eye-in-hand",
        12.0,
        &["drop-frames@2:3", "move-target@3:0.03:150"],
    );
    let r = run(&s);
    let j = &r.summary.report.vision;
    assert_eq!(j.reinitialisations, 1, "{j:?}");
    assert_eq!(j.episodes.len(), 1, "{j:?}");
    let e = &j.episodes[0];
    assert!(e.reinitialised, "{e:?}");
    // Re-initialised on the frame after `reinit_after` failed ones, settled, then tracked.
    let back = e.back_s.unwrap();
    let frame = 1.0 / s.spec.camera.rate_hz;
    let expected = 5.0 + s.latency_ticks() as f64 * s.period_s;
    assert!(
        back > expected && back < expected + (s.spec.vision.reinit_after as f64 + 1.0) * frame,
        "{e:?}"
    );
    assert!(e.settled_s.is_some(), "{e:?}");
    assert_eq!(j.joint_limits.joint_limit_ticks, 0);
    assert!(!r.summary.report.safe_stop);
    assert!(r.summary.converged, "{}", r.summary.json["final"]);
}

#[test]
fn a_burst_of_outliers_holds_the_arm_and_never_re_initialises() {
    // Half a second of frames 40 px off: every one fails the gate, the re-initialisation is
    // tried and refused (no pose explains them), vision is lost for the burst and comes back.
    let s = scenario("puma-eye-in-hand", 6.0, &["outliers@2:0.5"]);
    let r = run(&s);
    let j = &r.summary.report.vision;
    assert_eq!(j.reinitialisations, 0, "{j:?}");
    assert_eq!(j.losses, 1, "{j:?}");
    assert!(r.summary.converged, "{}", r.summary.json["final"]);
    assert_eq!(j.joint_limits.joint_limit_ticks, 0);
}

#[test]
fn a_frozen_camera_is_a_vision_loss_not_fresh_vision() {
    // For 1 s from 2 s the camera sends its last frame again and again (same capture time and
    // features, new sequence numbers). The observer takes none of them: vision is lost 0.2 s
    // after the last real frame, the arm holds, and the first new capture brings it back.
    let s = scenario("puma-eye-in-hand", 6.0, &["freeze-frame@2:1"]);
    let r = run(&s);
    let j = &r.summary.report.vision;
    assert_eq!((j.losses, j.reinitialisations), (1, 0), "{j:?}");
    let e = &j.episodes[0];
    let (frame, latency) = (
        1.0 / s.spec.camera.rate_hz,
        s.latency_ticks() as f64 * s.period_s,
    );
    // The last frame taken was captured in the frame period before 2 s (the episode gives
    // its capture time); the first one back was captured at or after 3 s.
    assert!(
        e.last_frame_s < 2.0 && e.last_frame_s > 2.0 - frame - 1e-9,
        "{e:?}"
    );
    let lost = e.lost_s.unwrap();
    assert!(
        (lost - (e.last_frame_s + s.spec.vision.lost_after_s)).abs() < 2.0 * s.period_s,
        "{e:?}"
    );
    let back = e.back_s.unwrap();
    assert!(
        back >= 3.0 + latency && back < 3.0 + latency + frame + 1e-9,
        "{e:?}"
    );
    // While frozen, no row is TRACKING after the loss began, and the controller holds.
    let h = s.period_s;
    let frozen = &r.rows[(lost / h) as usize + 1..(back / h) as usize];
    assert!(
        frozen
            .iter()
            .all(|row| row.vision != VisionState::Tracking.code() as u8)
    );
    // Every frozen frame (one per frame period of the second) was refused, the first one too
    // (the later ones are also past the observer's history).
    let frozen_frames = (1.0 * s.spec.camera.rate_hz) as u64;
    let refused = r.summary.report.camera.rejected;
    assert!(
        refused >= frozen_frames,
        "{refused} refused, {frozen_frames} frozen"
    );
    assert_eq!(j.joint_limits.joint_limit_ticks, 0);
    assert!(r.summary.converged, "{}", r.summary.json["final"]);
}
