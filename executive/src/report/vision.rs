//! The report's account of vision: every loss of the camera (no frame accepted for
//! `vision.lost_after_s`) and every re-initialisation of the estimate from a frame, what the
//! controller did meanwhile and how far the pose error moved; and the joint-limit events.
//! Built row by row like the rest of the report, with a bounded list.

use super::schema::{JointLimitAccount, VisionEpisode, VisionReport};
use super::{Derived, Row};
use runtime::contract::{ControllerMode, VisionState, flags};

/// The most episodes listed; past it they are counted only.
pub const MAX_EPISODES: usize = 64;

/// An episode still open: from the first row not tracking to the row tracking again.
#[derive(Clone, Copy, Debug)]
struct Open {
    last_frame_tick: u64,
    lost_tick: Option<u64>,
    back_tick: Option<u64>,
    reinitialisations_before: u32,
    position_error_at_start: f64,
    max_position_error: f64,
    vision_hold_ticks: u64,
    safe_stop_tick: Option<u64>,
}

/// The accumulator behind [`VisionReport`].
#[derive(Clone, Debug, Default)]
pub struct VisionAccount {
    open: Option<Open>,
    episodes: Vec<VisionEpisode>,
    not_listed: u64,
    losses: u64,
    reinitialisations: u32,
    vision_hold_ticks: u64,
    limit_hold_ticks: u64,
    limit_holds: u64,
    first_limit_hold_tick: Option<u64>,
    joint_limit_ticks: u64,
    first_joint_limit_tick: Option<u64>,
    prev_mode: u8,
    prev_error: Option<f64>,
}

impl VisionAccount {
    /// Adds the next row (in tick order).
    pub fn push(&mut self, row: &Row, derived: &Derived, h: f64) {
        let tracking = row.vision == VisionState::Tracking.code() as u8;
        let mode = row.mode;
        if mode == ControllerMode::VisionHold.code() as u8 {
            self.vision_hold_ticks += 1;
        }
        if mode == ControllerMode::LimitHold.code() as u8 {
            self.limit_hold_ticks += 1;
            self.first_limit_hold_tick.get_or_insert(row.tick);
            if self.prev_mode != mode {
                self.limit_holds += 1;
            }
        }
        if row.flags & flags::JOINT_LIMIT != 0 {
            self.joint_limit_ticks += 1;
            self.first_joint_limit_tick.get_or_insert(row.tick);
        }
        if !tracking && self.open.is_none() {
            self.open = Some(Open {
                last_frame_tick: row.tick.saturating_sub(row.age_ticks),
                lost_tick: None,
                back_tick: None,
                reinitialisations_before: self.reinitialisations,
                // The error on the tick before the episode: where the loss found the arm.
                position_error_at_start: self.prev_error.unwrap_or(derived.position_error),
                max_position_error: self
                    .prev_error
                    .unwrap_or(derived.position_error)
                    .max(derived.position_error),
                vision_hold_ticks: 0,
                safe_stop_tick: None,
            });
        }
        if let Some(o) = self.open.as_mut() {
            o.max_position_error = o.max_position_error.max(derived.position_error);
            if mode == ControllerMode::VisionHold.code() as u8 {
                o.vision_hold_ticks += 1;
            }
            if row.vision == VisionState::Lost.code() as u8 && o.lost_tick.is_none() {
                o.lost_tick = Some(row.tick);
            }
            if row.vision != VisionState::Lost.code() as u8
                && o.lost_tick.is_some()
                && o.back_tick.is_none()
            {
                o.back_tick = Some(row.tick);
            }
            if row.flags & flags::SAFE_STOP != 0 && o.safe_stop_tick.is_none() {
                o.safe_stop_tick = Some(row.tick);
            }
        }
        self.reinitialisations = self.reinitialisations.max(row.reinitialisations);
        if tracking {
            self.close(Some(row.tick), row.tick, h);
        }
        self.prev_mode = mode;
        self.prev_error = Some(derived.position_error);
    }

    /// Lists the open episode: settled at `settled`, or still open at `last`.
    fn close(&mut self, settled: Option<u64>, last: u64, h: f64) {
        let Some(o) = self.open.take() else { return };
        let reinitialised = self.reinitialisations > o.reinitialisations_before;
        if o.lost_tick.is_some() {
            self.losses += 1;
        } else if !reinitialised {
            // Settling without a loss or a re-initialisation does not happen; nothing to name.
            return;
        }
        if self.episodes.len() >= MAX_EPISODES {
            self.not_listed += 1;
            return;
        }
        let s = |t: u64| t as f64 * h;
        let end = o.back_tick.or(settled).unwrap_or(last);
        self.episodes.push(VisionEpisode {
            kind: if o.lost_tick.is_some() {
                "loss"
            } else {
                "re-initialisation"
            }
            .into(),
            last_frame_s: s(o.last_frame_tick),
            lost_s: o.lost_tick.map(s),
            back_s: o.back_tick.map(s),
            settled_s: settled.map(s),
            length_s: o
                .lost_tick
                .map(|_| s(end.saturating_sub(o.last_frame_tick))),
            vision_hold_s: s(o.vision_hold_ticks),
            reinitialised,
            safe_stop_s: o.safe_stop_tick.map(s),
            position_error_at_start_m: o.position_error_at_start,
            max_position_error_m: o.max_position_error,
        });
    }

    /// The account at the end of the run: an episode still open is listed as it stands, its
    /// length running to the last tick.
    pub fn report(&self, h: f64, last_tick: Option<u64>) -> VisionReport {
        let mut this = self.clone();
        if let Some(last) = last_tick {
            this.close(None, last, h);
        }
        VisionReport {
            losses: this.losses,
            reinitialisations: this.reinitialisations,
            vision_hold_ticks: this.vision_hold_ticks,
            episodes: this.episodes,
            episodes_not_listed: this.not_listed,
            joint_limits: JointLimitAccount {
                limit_holds: this.limit_holds,
                limit_hold_ticks: this.limit_hold_ticks,
                first_limit_hold_s: this.first_limit_hold_tick.map(|t| t as f64 * h),
                joint_limit_ticks: this.joint_limit_ticks,
                first_joint_limit_s: this.first_joint_limit_tick.map(|t| t as f64 * h),
            },
        }
    }
}

/// report.txt's lines for the account: one per episode, then the joint limits.
pub fn lines(v: &VisionReport) -> String {
    let mut t = String::new();
    if v.episodes.is_empty() && v.reinitialisations == 0 {
        t += "vision: no loss\n";
    } else {
        t += &format!(
            "vision: {} loss(es), {} re-initialisation(s) of the estimate from a frame\n",
            v.losses, v.reinitialisations
        );
    }
    for e in &v.episodes {
        let at = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.3} s"));
        let what = if e.kind == "loss" {
            format!(
                "  loss: last frame {:.3} s, lost {}, frames back {}, settled {}, {} without an accepted frame; held {:.3} s",
                e.last_frame_s,
                at(e.lost_s),
                at(e.back_s),
                at(e.settled_s),
                e.length_s.map_or("-".into(), |l| format!("{l:.3} s")),
                e.vision_hold_s
            )
        } else {
            format!(
                "  re-initialisation: last frame accepted {:.3} s, settled {}; held {:.3} s",
                e.last_frame_s,
                at(e.settled_s),
                e.vision_hold_s
            )
        };
        t += &what;
        if e.reinitialised && e.kind == "loss" {
            t += ", re-initialised from a frame";
        }
        if let Some(s) = e.safe_stop_s {
            t += &format!(", safe stop at {s:.3} s");
        }
        t += &format!(
            "; pose error {:.2} mm at the start, at most {:.2} mm\n",
            e.position_error_at_start_m * 1e3,
            e.max_position_error_m * 1e3
        );
    }
    if v.episodes_not_listed > 0 {
        t += &format!("  ... and {} more not listed\n", v.episodes_not_listed);
    }
    let j = &v.joint_limits;
    t += &format!(
        "joint limits: {} hold(s) at the margin ({} ticks{}), {} ticks at a limit{}\n",
        j.limit_holds,
        j.limit_hold_ticks,
        j.first_limit_hold_s
            .map_or(String::new(), |s| format!(", first at {s:.3} s")),
        j.joint_limit_ticks,
        j.first_joint_limit_s
            .map_or(String::new(), |s| format!(", first at {s:.3} s"))
    );
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::robot::JointVector;
    use model::se3::RigidMotion;
    use nalgebra::Vector6;

    const H: f64 = 1e-3;

    fn row(tick: u64, vision: VisionState, mode: ControllerMode, age: u64, reinit: u32) -> Row {
        Row {
            tick,
            q: JointVector::zeros(),
            qd: JointVector::zeros(),
            command: JointVector::zeros(),
            truth: RigidMotion::identity(),
            estimate: RigidMotion::identity(),
            u_c: Vector6::zeros(),
            u_e: Vector6::zeros(),
            xi: JointVector::zeros(),
            mode: mode.code() as u8,
            flags: 0,
            vision: vision.code() as u8,
            age_ticks: age,
            reinitialisations: reinit,
            w_theta: 0.0,
        }
    }

    fn derived(position_error: f64) -> Derived {
        Derived {
            e_c: Vector6::zeros(),
            e_e: Vector6::zeros(),
            norm_x: 0.0,
            v: 0.0,
            w: 0.0,
            u_nu: 0.0,
            position_error,
            rotation_error: 0.0,
            estimation_position_error: 0.0,
            estimation_rotation_error: 0.0,
        }
    }

    /// Ticks 0–99 tracking (last frame captured at 90), lost 100–299 (held), settling 300–349,
    /// tracking from 350; the pose error 1 mm before, up to 3 mm during.
    /// `reinit`: the re-initialisation count before the loss and from its settling on.
    fn one_loss(acc: &mut VisionAccount, offset: u64, reinit: (u32, u32)) {
        use ControllerMode::{Track, VisionHold};
        use VisionState::{Lost, Settling, Tracking};
        for k in 0..400 {
            let t = offset + k;
            let (v, m, e) = match k {
                0..100 => (Tracking, Track, 1e-3),
                100..300 => (Lost, VisionHold, 1e-3 + 1e-5 * (k - 100) as f64),
                300..350 => (Settling, VisionHold, 3e-3),
                _ => (Tracking, Track, 2e-3),
            };
            let age = if k < 300 { k.saturating_sub(90) } else { 0 };
            let n = if k < 300 { reinit.0 } else { reinit.1 };
            acc.push(&row(t, v, m, age, n), &derived(e), H);
        }
    }

    #[test]
    fn a_loss_is_listed_with_its_times_hold_and_errors() {
        let mut acc = VisionAccount::default();
        one_loss(&mut acc, 0, (0, 0));
        let r = acc.report(H, Some(399));
        assert_eq!(
            (r.losses, r.reinitialisations, r.vision_hold_ticks),
            (1, 0, 250)
        );
        let e = &r.episodes[..];
        assert_eq!(e.len(), 1, "{r:?}");
        let e = &e[0];
        assert_eq!(e.kind, "loss");
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(e.last_frame_s, 0.090), "{e:?}");
        assert!(close(e.lost_s.unwrap(), 0.100), "{e:?}");
        assert!(close(e.back_s.unwrap(), 0.300), "{e:?}");
        assert!(close(e.settled_s.unwrap(), 0.350), "{e:?}");
        assert!(close(e.length_s.unwrap(), 0.210), "{e:?}");
        assert!(close(e.vision_hold_s, 0.250), "{e:?}");
        assert!(close(e.position_error_at_start_m, 1e-3), "{e:?}");
        assert!(close(e.max_position_error_m, 3e-3), "{e:?}");
        assert!(!e.reinitialised && e.safe_stop_s.is_none());
        let text = lines(&r);
        assert!(
            text.contains("lost 0.100 s, frames back 0.300 s, settled 0.350 s"),
            "{text}"
        );
    }

    /// Joint-limit holds are counted as holds (each run of LIMIT_HOLD one) and in ticks, and
    /// the plant's JOINT_LIMIT flag in ticks, each with its first time.
    #[test]
    fn joint_limit_holds_and_ticks_at_a_limit_are_counted() {
        use ControllerMode::{LimitHold, Track};
        let mut acc = VisionAccount::default();
        for k in 0..100u64 {
            let m = if (10..20).contains(&k) || (50..55).contains(&k) {
                LimitHold
            } else {
                Track
            };
            let mut r = row(k, VisionState::Tracking, m, 0, 0);
            if (30..33).contains(&k) {
                r.flags = flags::JOINT_LIMIT;
            }
            acc.push(&r, &derived(1e-3), H);
        }
        let j = acc.report(H, Some(99)).joint_limits;
        assert_eq!(
            (j.limit_holds, j.limit_hold_ticks, j.joint_limit_ticks),
            (2, 15, 3)
        );
        assert!((j.first_limit_hold_s.unwrap() - 0.010).abs() < 1e-12);
        assert!((j.first_joint_limit_s.unwrap() - 0.030).abs() < 1e-12);
        assert!(lines(&acc.report(H, Some(99))).contains("2 hold(s) at the margin (15 ticks, first at 0.010 s), 3 ticks at a limit, first at 0.030 s"));
    }

    #[test]
    fn an_open_loss_runs_to_the_end_and_the_list_is_bounded() {
        let mut acc = VisionAccount::default();
        for i in 0..(MAX_EPISODES as u64 + 3) {
            let n = i as u32;
            one_loss(&mut acc, i * 400, if i == 0 { (0, 0) } else { (n, n + 1) });
        }
        // A last loss the run ends in, re-initialised on the way.
        let t0 = (MAX_EPISODES as u64 + 3) * 400;
        acc.push(
            &row(t0, VisionState::Lost, ControllerMode::VisionHold, 250, 100),
            &derived(1e-3),
            H,
        );
        let r = acc.report(H, Some(t0 + 50));
        assert_eq!(r.episodes.len(), MAX_EPISODES);
        assert_eq!(r.episodes_not_listed, 4);
        assert_eq!(r.losses, MAX_EPISODES as u64 + 4);
        // Each listed loss after the first was re-initialised (the counter rose).
        assert!(r.episodes[1].reinitialised && !r.episodes[0].reinitialised);
        // The open one alone: its length runs to the last tick.
        let mut alone = VisionAccount::default();
        alone.push(
            &row(1000, VisionState::Lost, ControllerMode::VisionHold, 210, 0),
            &derived(1e-3),
            H,
        );
        let r = alone.report(H, Some(1500));
        let e = &r.episodes[0];
        assert_eq!((e.back_s, e.settled_s), (None, None));
        assert!((e.length_s.unwrap() - 0.710).abs() < 1e-12, "{e:?}");
    }
}
