//! What the supervisor keeps of the recorded topics, in bounded memory: the topics are joined
//! by tick in a ring, each completed tick becomes a report row at once (to the report's
//! accumulators and trajectory.csv), and the per-tick facts the fault windows need are kept
//! for the last few seconds only. The run log has every sample; this has what the report
//! needs.

use crate::report::figures::RunFigures;
use crate::report::{Accumulator, FrameRecord, Row, Trajectory};
use model::robot::JointVector;
use nalgebra::Vector6;
use runtime::contract::{
    self, CameraFrame, ControllerMode, ControllerTelemetry, GroundTruth, JointState, PoseEstimate,
    TorqueCommand, flags,
};
use runtime::driver::Mode;
use runtime::monitor::{Path, PathId};
use runtime::scenario::Scenario;
use serde_json::{Value, json};

/// Ticks held for the join: a tick is completed once every topic has it, or once the plant
/// is this far past it (the observer or controller skipped it), or at the end. More than the
/// plant may run ahead of the recording in lockstep ([`contract::RECORDER_SLACK`]): the
/// recorder reads the ground truth before the states, and while it reads, the plant goes on,
/// so a state can be read up to that far ahead of the ground truth of its tick. With a lag of
/// 1000, below the slack of 1024, a lockstep run whose recorder was stalled closed 13 ticks
/// before their ground truth was read (once in 22 runs of the stalled-recorder test).
const JOIN_LAG: u64 = 2 * contract::RECORDER_SLACK;
/// Slots of the join ring and of the fault facts (more than the lag plus one recorder buffer).
const RING: usize = 8192;
/// Events kept for the report; past it they are counted.
pub const MAX_EVENTS: usize = 10_000;

#[derive(Clone, Copy, Default)]
struct Slot {
    tick: u64,
    gt: Option<GroundTruth>,
    joint_state: Option<JointState>,
    pe: Option<PoseEstimate>,
    tel: Option<ControllerTelemetry>,
    tc: Option<TorqueCommand>,
}

impl Slot {
    fn complete(&self) -> bool {
        self.gt.is_some()
            && self.joint_state.is_some()
            && self.pe.is_some()
            && self.tel.is_some()
            && self.tc.is_some()
    }
}

/// Per tick, what the fault windows count.
#[derive(Clone, Copy, Default)]
struct Facts {
    tick: u64,
    /// JointState k + 1 flagged the torque of tick k as missed.
    missed: bool,
    hold: u32,
    safe_stop: bool,
    rejected: u64,
    frames: u32,
}

/// Something the executive saw or did, at the tick the plant had reached.
#[derive(Clone, Debug)]
pub struct Event {
    pub tick: u64,
    /// An injected fault (the rest are reactions and observations).
    pub injected: bool,
    pub text: String,
}

/// Paths the executive measures from the samples' own stamps while the run goes (for
/// `--metrics`; the processes' own histograms come with their summaries at the end). Fixed
/// histograms: bounded however long the run.
pub struct LivePaths {
    /// Joint state k published → torque k published (the controller's path).
    pub state_to_torque: Path,
    /// Frame captured → the first estimate that used it published (the observer's path).
    pub vision: Path,
    /// The controller's compute, from its telemetry.
    pub controller_step: Path,
    last_frame: i64,
}

impl LivePaths {
    /// With the deadlines the processes enforce in `mode` (none in lockstep).
    pub fn new(scenario: &Scenario, mode: Mode) -> Self {
        let enforce = |us: u32| (mode == Mode::Realtime).then_some(u64::from(us) * 1000);
        let d = &scenario.spec.deadlines;
        Self {
            state_to_torque: Path::new(PathId::StateToTorquePublished, enforce(d.torque_us)),
            vision: Path::new(PathId::VisionCaptureToEstimate, enforce(d.vision_us)),
            controller_step: Path::new(PathId::ControllerStep, None),
            last_frame: -1,
        }
    }

    pub fn all(&self) -> Vec<&Path> {
        vec![&self.state_to_torque, &self.vision, &self.controller_step]
    }
}

/// Everything the supervisor records for the report.
pub struct Recorder {
    pub live: LivePaths,
    ticks: u64,
    period_s: f64,
    latency_ticks: u64,
    second: u64,
    frames_per_second: f64,
    join: Vec<Slot>,
    /// The next tick to complete.
    next: u64,
    newest: Option<u64>,
    e: Option<PoseEstimate>,
    t: Option<ControllerTelemetry>,
    c: Option<TorqueCommand>,
    /// Ticks without the plant's state or ground truth.
    pub missing: u64,
    /// Ticks before the observer and controller had answered at all.
    pub before_first: u64,
    /// Ticks whose estimate, telemetry or torque came from an earlier tick.
    pub filled: u64,
    /// Samples that came after their tick was completed (not in the report's rows).
    pub late: u64,
    pub acc: Accumulator,
    csv: Option<Trajectory>,
    /// The first write of trajectory.csv that failed.
    pub csv_error: Option<std::io::Error>,
    facts: Vec<Facts>,
    prev_rejected: Option<u64>,
    pub last_joint_state: Option<JointState>,
    pub last_pe: Option<PoseEstimate>,
    /// Recorded states flagged TORQUE_MISSED.
    pub flagged_misses: u64,
    /// Realtime: the warm-up's ticks, whose misses the plant does not count (nor does this).
    warmup_ticks: u64,
    pub safe_stop_entered: bool,
    pub events: Vec<Event>,
    pub events_dropped: u64,
    /// Fault windows done, by the index of their event.
    windows: Vec<(usize, Value)>,
    /// Injected faults whose window is not done yet.
    windows_open: usize,
}

impl Recorder {
    /// `csv`: trajectory.csv, written as the rows complete.
    pub fn new(scenario: &Scenario, mode: Mode, csv: Option<Trajectory>) -> Self {
        Self {
            live: LivePaths::new(scenario, mode),
            ticks: scenario.ticks,
            period_s: scenario.period_s,
            latency_ticks: scenario.latency_ticks(),
            second: (1.0 / scenario.period_s).round() as u64,
            frames_per_second: scenario.spec.camera.rate_hz,
            join: vec![Slot::default(); RING],
            next: 0,
            newest: None,
            e: None,
            t: None,
            c: None,
            missing: 0,
            before_first: 0,
            filled: 0,
            late: 0,
            acc: Accumulator::new(scenario),
            csv,
            csv_error: None,
            facts: vec![Facts::default(); RING],
            prev_rejected: None,
            last_joint_state: None,
            last_pe: None,
            flagged_misses: 0,
            warmup_ticks: match mode {
                Mode::Realtime => scenario.warmup_ticks(),
                Mode::Lockstep => 0,
            },
            safe_stop_entered: false,
            events: vec![],
            events_dropped: 0,
            windows: vec![],
            windows_open: 0,
        }
    }

    /// The tick the plant has reached (its newest state recorded).
    pub fn tick(&self) -> u64 {
        self.last_joint_state.map_or(0, |j| j.seq)
    }

    /// The run's figures as recorded so far (the camera's dropped frames are the plant's to
    /// say, at the end).
    pub fn figures(&self, scenario: &Scenario) -> RunFigures {
        let tick = self.tick();
        RunFigures {
            tick,
            ticks_planned: scenario.ticks,
            simulated_s: tick as f64 * scenario.period_s,
            torque_misses: self.flagged_misses,
            safe_stop: self
                .last_joint_state
                .is_some_and(|j| j.flags & flags::SAFE_STOP != 0),
            safe_stop_entered: self.safe_stop_entered,
            frames_accepted: self.last_pe.map_or(0, |e| e.frames_accepted),
            frames_rejected: self.last_pe.map_or(0, |e| e.frames_rejected),
            frames_dropped: None,
        }
    }

    fn facts(&mut self, tick: u64) -> Option<&mut Facts> {
        let f = &mut self.facts[tick as usize % RING];
        if f.tick != tick {
            // Older than the ring holds: too late to count.
            if tick < f.tick {
                return None;
            }
            *f = Facts {
                tick,
                ..Facts::default()
            };
        }
        Some(f)
    }

    /// The join slot of `tick`, or None when the tick was completed already.
    fn slot(&mut self, scenario: &Scenario, tick: u64) -> Option<&mut Slot> {
        if tick < self.next || tick > self.ticks {
            self.late += u64::from(tick < self.next);
            return None;
        }
        // The ring must not wrap over a tick still open.
        while tick >= self.next + RING as u64 {
            self.complete_next(scenario);
        }
        let slot = &mut self.join[tick as usize % RING];
        if slot.tick != tick {
            *slot = Slot {
                tick,
                ..Slot::default()
            };
        }
        Some(slot)
    }

    pub fn ground_truth(&mut self, scenario: &Scenario, g: &GroundTruth) {
        if let Some(slot) = self.slot(scenario, g.seq) {
            slot.gt = Some(*g);
        }
    }

    pub fn joint_state(&mut self, scenario: &Scenario, joint_state: &JointState) {
        self.last_joint_state = Some(*joint_state);
        self.newest = Some(
            self.newest
                .map_or(joint_state.seq, |n| n.max(joint_state.seq)),
        );
        if joint_state.flags & flags::TORQUE_MISSED != 0 {
            // State k's flag is tick k − 1's miss; the warm-up's are not counted, as the
            // plant's round-trip path and the miss budget do not count them.
            if joint_state.seq > self.warmup_ticks {
                self.flagged_misses += 1;
            }
            if joint_state.seq > 0
                && let Some(f) = self.facts(joint_state.seq - 1)
            {
                f.missed = true;
            }
        }
        if joint_state.flags & flags::SAFE_STOP != 0 {
            self.safe_stop_entered = true;
            if let Some(f) = self.facts(joint_state.seq) {
                f.safe_stop = true;
            }
        }
        if let Some(slot) = self.slot(scenario, joint_state.seq) {
            slot.joint_state = Some(*joint_state);
        }
    }

    pub fn pose_estimate(&mut self, scenario: &Scenario, e: &PoseEstimate) {
        self.last_pe = Some(*e);
        // Rejections as increments of the observer's counter (a restarted observer starts it
        // again from zero).
        if let Some(p) = self.prev_rejected {
            let inc = if e.frames_rejected >= p {
                e.frames_rejected - p
            } else {
                e.frames_rejected
            };
            if let Some(f) = self.facts(e.seq) {
                f.rejected += inc;
            }
        }
        self.prev_rejected = Some(e.frames_rejected);
        if e.frame_seq >= 0 && e.frame_seq != self.live.last_frame {
            self.live.last_frame = e.frame_seq;
            self.live
                .vision
                .record(e.publish_ns.saturating_sub(e.frame_capture_ns));
        }
        if let Some(slot) = self.slot(scenario, e.seq) {
            slot.pe = Some(*e);
        }
    }

    /// The θ̂ of the last telemetry joined into a row.
    pub fn last_theta_hat(&self) -> Option<model::robot::Theta> {
        self.t
            .map(|t| model::robot::Theta::from_column_slice(&t.theta_hat))
    }

    pub fn telemetry(&mut self, scenario: &Scenario, t: &ControllerTelemetry) {
        if t.compute_ns > 0 {
            self.live.controller_step.record(t.compute_ns);
        }
        if let Some(slot) = self.slot(scenario, t.seq) {
            slot.tel = Some(*t);
        }
    }

    pub fn torque(&mut self, scenario: &Scenario, c: &TorqueCommand) {
        if c.mode != ControllerMode::Track.code()
            && let Some(f) = self.facts(c.seq)
        {
            f.hold += 1;
        }
        let state = self.slot(scenario, c.seq).and_then(|slot| {
            slot.tc = Some(*c);
            slot.joint_state
        });
        if let Some(j) = state {
            self.live
                .state_to_torque
                .record(c.publish_ns.saturating_sub(j.publish_ns));
        }
    }

    pub fn camera_frame(&mut self, f: &CameraFrame) {
        if let Some(x) = self.facts(f.capture_tick) {
            x.frames += 1;
        }
        self.acc.push_frame(FrameRecord {
            publish_tick: f.capture_tick + self.latency_ticks,
            capture_tick: f.capture_tick,
            seq: f.seq,
            features: f.to_features(),
        });
    }

    /// Completes the ticks every topic has reached, and those the plant is far past; then
    /// the fault windows whose second after is over. Called after each drain of the topics.
    pub fn settle(&mut self, scenario: &Scenario) {
        let Some(newest) = self.newest else {
            return;
        };
        while self.next <= self.ticks.min(newest) {
            let slot = &self.join[self.next as usize % RING];
            let ready = slot.tick == self.next && slot.complete();
            if !ready && newest < self.next + JOIN_LAG {
                break;
            }
            self.complete_next(scenario);
        }
        self.close_windows(false);
    }

    /// Completes every tick left, at the end of the run.
    pub fn finish(&mut self, scenario: &Scenario) -> Option<std::io::Error> {
        let reached = self.newest.map_or(0, |n| n.min(self.ticks) + 1);
        while self.next < reached {
            self.complete_next(scenario);
        }
        // Ticks never recorded at all.
        self.missing += (self.ticks + 1).saturating_sub(self.next.max(reached));
        self.next = self.ticks + 1;
        self.close_windows(true);
        if let Some(csv) = self.csv.take()
            && let Err(e) = csv.finish()
        {
            self.csv_error.get_or_insert(e);
        }
        self.csv_error.take()
    }

    /// Tick `next` becomes a row: when the observer or controller skipped it (realtime
    /// catches up by taking the newest state), their previous samples stand in, which is what
    /// the plant had: it held the previous torque.
    fn complete_next(&mut self, scenario: &Scenario) {
        let k = self.next;
        self.next += 1;
        let slot = self.join[k as usize % RING];
        let slot = if slot.tick == k {
            slot
        } else {
            Slot::default()
        };
        let (Some(g), Some(j)) = (slot.gt, slot.joint_state) else {
            self.missing += 1;
            return;
        };
        if slot.pe.is_none() || slot.tel.is_none() || slot.tc.is_none() {
            self.filled += 1;
        }
        self.e = slot.pe.or(self.e);
        self.t = slot.tel.or(self.t);
        self.c = slot.tc.or(self.c);
        let (Some(e), Some(t), Some(c)) = (self.e, self.t, self.c) else {
            self.before_first += 1;
            return;
        };
        let row = Row {
            tick: k,
            q: JointVector::from_column_slice(&j.q),
            qd: JointVector::from_column_slice(&j.qd),
            command: JointVector::from_column_slice(&c.tau),
            truth: contract::motion(&g.p_co, &g.r_co),
            estimate: contract::motion(&e.p, &e.r),
            u_c: Vector6::from_column_slice(&t.u_c),
            u_e: Vector6::from_column_slice(&e.u_e),
            xi: JointVector::from_column_slice(&t.xi),
            mode: t.mode as u8,
            flags: j.flags & !(flags::FINAL | flags::TORQUE_MISSED),
            vision: e.vision as u8,
            age_ticks: e.vision_age_ns / ((scenario.period_s * 1e9).round() as u64).max(1),
            reinitialisations: e.reinitialisations,
            w_theta: crate::report::parameters::storage_term(scenario, &t.theta_hat),
        };
        let d = self.acc.push(scenario, &row);
        if self.csv_error.is_none()
            && let Some(csv) = self.csv.as_mut()
            && let Err(e) = csv.row(&row, &d)
        {
            self.csv_error = Some(e);
        }
    }

    /// Records an observation or reaction at the tick reached.
    pub fn note(&mut self, text: String) {
        let tick = self.tick();
        self.push_event(tick, false, text);
    }

    /// Records an injected fault at `tick`.
    pub fn injected(&mut self, tick: u64, text: String) {
        self.push_event(tick, true, text);
    }

    fn push_event(&mut self, tick: u64, injected: bool, text: String) {
        if self.events.len() < MAX_EVENTS {
            self.windows_open += usize::from(injected);
            self.events.push(Event {
                tick,
                injected,
                text,
            });
        } else {
            self.events_dropped += 1;
        }
    }

    /// The events as the report lists them, in tick order.
    pub fn faults(&self) -> Vec<String> {
        let mut e = self.events.clone();
        e.sort_by_key(|e| e.tick);
        let mut out: Vec<String> = e.into_iter().map(|e| e.text).collect();
        if self.events_dropped > 0 {
            out.push(format!(
                "{} more events not kept (at most {MAX_EVENTS})",
                self.events_dropped
            ));
        }
        out
    }

    /// The window of every injected fault whose second after is over (all of them at the end,
    /// those never reached as such).
    fn close_windows(&mut self, end: bool) {
        if self.windows_open == 0 {
            return;
        }
        let w = self.second;
        let reached = self.tick();
        let mut injected: Vec<(usize, u64)> = self
            .events
            .iter()
            .enumerate()
            .filter(|(_, e)| e.injected)
            .map(|(i, e)| (i, e.tick))
            .collect();
        injected.sort_by_key(|(_, t)| *t);
        for (n, &(i, t)) in injected.iter().enumerate() {
            if self.windows.iter().any(|(j, _)| *j == i) {
                continue;
            }
            let done = reached >= t + w + JOIN_LAG.min(w);
            if !done && !end {
                continue;
            }
            let text = self.events[i].text.clone();
            if t > reached {
                self.windows_open -= 1;
                self.windows.push((
                    i,
                    json!({
                        "fault": text,
                        "tick": t,
                        "t_s": t as f64 * self.period_s,
                        "reactions": [format!("not reached: the run ended at tick {reached}")],
                    }),
                ));
                continue;
            }
            let count = |r: std::ops::Range<u64>| self.counts(r);
            let before = count(t.saturating_sub(w)..t);
            let after = count(t..t + w);
            // Reactions belong to the latest fault before them: up to the next one (or 1 s).
            let next = injected[n + 1..]
                .iter()
                .map(|(_, k)| *k)
                .find(|&k| k > t)
                .unwrap_or(u64::MAX);
            let reacting = t..(t + w).min(next);
            let reactions: Vec<&str> = self
                .events
                .iter()
                .filter(|e| !e.injected && reacting.contains(&e.tick))
                .map(|e| e.text.as_str())
                .collect();
            let v = json!({
                "fault": text,
                "tick": t,
                "t_s": t as f64 * self.period_s,
                "torque_misses_1s_before": before.map(|c| c.missed),
                "torque_misses_1s_after": after.map(|c| c.missed),
                "hold_ticks_1s_after": after.map(|c| c.hold),
                "safe_stop_ticks_1s_after": after.map(|c| c.safe_stop),
                "frames_rejected_1s_after": after.map(|c| c.rejected),
                "frames_recorded_1s_after": after.map(|c| c.frames),
                "frames_expected_1s": (self.frames_per_second * w as f64 * self.period_s).round(),
                "reactions": reactions,
            });
            self.windows_open -= 1;
            self.windows.push((i, v));
        }
    }

    fn counts(&self, range: std::ops::Range<u64>) -> Option<Counts> {
        let mut c = Counts::default();
        for k in range {
            let f = &self.facts[k as usize % RING];
            if f.tick == k {
                c.missed += u64::from(f.missed);
                c.hold += u64::from(f.hold);
                c.safe_stop += u64::from(f.safe_stop);
                c.rejected += f.rejected;
                c.frames += u64::from(f.frames);
            } else if f.tick > k {
                // Overwritten: the ring no longer holds this tick.
                return None;
            }
        }
        Some(c)
    }

    /// The fault windows, in tick order of their faults.
    pub fn fault_windows(&self) -> Value {
        let mut w: Vec<(u64, usize, &Value)> = self
            .windows
            .iter()
            .map(|(i, v)| (self.events[*i].tick, *i, v))
            .collect();
        w.sort_by_key(|(t, i, _)| (*t, *i));
        Value::Array(w.into_iter().map(|(_, _, v)| v.clone()).collect())
    }
}

/// What a fault window counts over its ticks.
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    missed: u64,
    hold: u64,
    safe_stop: u64,
    rejected: u64,
    frames: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(duration_s: f64) -> Scenario {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/puma-eye-in-hand.toml"
        );
        let s = Scenario::load(std::path::Path::new(path)).unwrap();
        s.with_duration(duration_s).unwrap()
    }

    const R_IDENTITY: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

    /// The samples of tick `k` (a plausible pose so that the rows derive).
    fn plant(r: &mut Recorder, scenario: &Scenario, k: u64, flags: u32) {
        r.ground_truth(
            scenario,
            &GroundTruth {
                seq: k,
                p_co: [0.0, 0.0, 0.5],
                r_co: R_IDENTITY,
                ..Default::default()
            },
        );
        r.joint_state(
            scenario,
            &JointState {
                seq: k,
                flags,
                ..Default::default()
            },
        );
    }

    fn observer(r: &mut Recorder, scenario: &Scenario, k: u64, rejected: u64) {
        r.pose_estimate(
            scenario,
            &PoseEstimate {
                seq: k,
                p: [0.0, 0.0, 0.5],
                r: R_IDENTITY,
                frames_rejected: rejected,
                ..Default::default()
            },
        );
    }

    fn controller(r: &mut Recorder, scenario: &Scenario, k: u64, mode: u32) {
        r.telemetry(
            scenario,
            &ControllerTelemetry {
                seq: k,
                mode,
                ..Default::default()
            },
        );
        r.torque(
            scenario,
            &TorqueCommand {
                seq: k,
                mode,
                ..Default::default()
            },
        );
    }

    /// The figures' torque misses (`--metrics`' vfx_torque_misses_total) leave out the
    /// realtime warm-up, as the plant's path and the miss budget do: a miss at tick 10 is not
    /// counted, one at tick 100 is; in lockstep there is no warm-up.
    #[test]
    fn misses_in_the_warm_up_are_not_counted_in_realtime() {
        let s = scenario(1.0);
        let warmup = s.warmup_ticks();
        assert!(warmup > 11 && warmup < 99, "{warmup}");
        for (mode, counted) in [(Mode::Realtime, 1), (Mode::Lockstep, 2)] {
            let mut r = Recorder::new(&s, mode, None);
            for k in 0..200 {
                let missed = k == 11 || k == 101;
                plant(&mut r, &s, k, if missed { flags::TORQUE_MISSED } else { 0 });
            }
            assert_eq!(r.figures(&s).torque_misses, counted, "{mode}");
        }
    }

    #[test]
    fn skipped_answers_are_filled_from_the_previous_tick_and_gaps_are_counted() {
        let s = scenario(3.0);
        let mut r = Recorder::new(&s, Mode::Lockstep, None);
        for k in 0..=s.ticks {
            if k == 100 {
                continue; // the plant's state of tick 100 never recorded
            }
            plant(&mut r, &s, k, 0);
            if k >= 2 && k != 500 {
                observer(&mut r, &s, k, 0);
            }
            if k >= 3 && k != 700 && k != 701 {
                controller(&mut r, &s, k, 0);
            }
            if k % 50 == 0 {
                r.settle(&s);
            }
        }
        assert!(r.finish(&s).is_none());
        assert_eq!(r.missing, 1);
        // Ticks 0, 1, 2 have no answer of both yet.
        assert_eq!(r.before_first, 3);
        // Ticks 0..3 (some answer missing), 500, 700 and 701.
        assert_eq!(r.filled, 3 + 3);
        assert_eq!(r.acc.rows() + r.before_first + r.missing, s.ticks + 1);
        assert_eq!(r.late, 0);
    }

    #[test]
    fn a_tick_is_held_until_its_answers_come_or_the_plant_is_far_past_it() {
        let s = scenario(5.0);
        let mut r = Recorder::new(&s, Mode::Lockstep, None);
        let last = JOIN_LAG + 200;
        for k in 0..=last {
            plant(&mut r, &s, k, 0);
            observer(&mut r, &s, k, 0);
            if k < 10 {
                controller(&mut r, &s, k, 0);
            }
        }
        r.settle(&s);
        // The controller stopped at tick 9: ticks up to last − JOIN_LAG are completed (filled),
        // the rest wait for an answer that may still come.
        assert_eq!(r.acc.rows(), last - JOIN_LAG + 1);
        for k in 10..=last {
            controller(&mut r, &s, k, 0);
        }
        r.settle(&s);
        assert_eq!(r.acc.rows(), last + 1);
        // Answers for a completed tick are late.
        assert_eq!(r.late, 2 * (last - JOIN_LAG + 1 - 10));
    }

    #[test]
    fn states_read_a_whole_recorder_slack_ahead_of_their_ground_truth_close_no_tick() {
        // A lockstep plant RECORDER_SLACK ticks ahead of what was read: the ground truths read,
        // then the states, answers and torques, which by then reach further (the plant went
        // on while the recorder read); the ground truths of those ticks come with the next
        // read. None of those ticks is closed without its ground truth.
        let s = scenario(5.0);
        let mut r = Recorder::new(&s, Mode::Lockstep, None);
        let ahead = contract::RECORDER_SLACK + 24;
        for k in 0..=ahead {
            r.joint_state(
                &s,
                &JointState {
                    seq: k,
                    ..Default::default()
                },
            );
            observer(&mut r, &s, k, 0);
            controller(&mut r, &s, k, 0);
        }
        r.settle(&s);
        for k in 0..=ahead {
            r.ground_truth(
                &s,
                &GroundTruth {
                    seq: k,
                    p_co: [0.0, 0.0, 0.5],
                    r_co: R_IDENTITY,
                    ..Default::default()
                },
            );
        }
        r.settle(&s);
        assert_eq!(r.missing, 0);
        assert_eq!(r.late, 0);
    }

    #[test]
    fn the_ring_never_wraps_over_an_open_tick() {
        let s = scenario(30.0);
        let mut r = Recorder::new(&s, Mode::Lockstep, None);
        // The executive stalled: the plant's states of many seconds arrive before anything else.
        for k in 0..20_000 {
            plant(&mut r, &s, k, 0);
        }
        assert_eq!(r.next, 20_000 - RING as u64);
        r.finish(&s);
        assert_eq!(r.before_first, 20_000);
        assert_eq!(r.missing, s.ticks + 1 - 20_000);
    }

    #[test]
    fn fault_windows_count_the_second_before_and_after() {
        let s = scenario(6.0);
        let mut r = Recorder::new(&s, Mode::Lockstep, None);
        r.injected(2000, "injected: a fault".into());
        r.injected(5500, "injected: one never reached".into());
        let mut rejected = 0;
        for k in 0..=4000 {
            // Misses flagged in the next state: 3 in the second before, 5 in the one after.
            let missed = matches!(k, 1500 | 1600 | 1999 | 2001 | 2002 | 2003 | 2500 | 2999);
            let safe = (2100..2150).contains(&k);
            let mut flags = 0;
            if missed {
                flags |= flags::TORQUE_MISSED;
            }
            if safe {
                flags |= flags::SAFE_STOP;
            }
            plant(&mut r, &s, k, flags);
            if (2010..2013).contains(&k) {
                rejected += 1;
            }
            observer(&mut r, &s, k, rejected);
            controller(&mut r, &s, k, u32::from((2200..2230).contains(&k)));
            if k == 2400 {
                r.note("a reaction".into());
            }
            if k % 100 == 0 {
                r.settle(&s);
            }
        }
        r.finish(&s);
        let w = r.fault_windows();
        let w = w.as_array().unwrap();
        assert_eq!(w.len(), 2);
        let f = &w[0];
        assert_eq!(f["tick"], 2000);
        // JointState k flags tick k − 1: 1500, 1600, 1999 flag ticks 1499, 1599, 1998.
        assert_eq!(f["torque_misses_1s_before"], 3);
        assert_eq!(f["torque_misses_1s_after"], 5);
        assert_eq!(f["safe_stop_ticks_1s_after"], 50);
        assert_eq!(f["hold_ticks_1s_after"], 30);
        assert_eq!(f["frames_rejected_1s_after"], 3);
        assert_eq!(f["reactions"], json!(["a reaction"]));
        assert!(
            w[1]["reactions"][0]
                .as_str()
                .unwrap()
                .starts_with("not reached")
        );
    }
}
