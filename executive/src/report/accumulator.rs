//! The run report from a stream of rows: every figure of the summary is an accumulator updated
//! row by row, and the plots keep a decimated copy, so a run of any length takes the same
//! memory. The batch [`super::summarise`] feeds the same code, so `bench sim` and
//! `executive run` compute one report.

use super::schema::{
    CameraCounts, ConvergenceTargets, ErrorStat, FinalErrors, PassivityCheck, RunReport,
    StateFailure, Ultimate, UubCheck,
};
use super::vision::VisionAccount;
use super::{Derived, FrameRecord, Row, RunFacts, Summary, ULTIMATE_WINDOW, derive, uub_radius};
use runtime::scenario::Scenario;
use serde_json::Value;

/// The most samples a plot keeps: past it, every other one is dropped and the stride doubles.
pub const PLOT_POINTS: usize = 4096;

/// Keeps every `stride`-th item pushed, at most `cap` of them.
#[derive(Clone, Debug)]
pub struct Decimated<T> {
    items: Vec<T>,
    stride: u64,
    seen: u64,
    cap: usize,
}

impl<T> Decimated<T> {
    pub fn new(cap: usize) -> Self {
        Self {
            items: Vec::with_capacity(cap),
            stride: 1,
            seen: 0,
            cap: cap.max(2),
        }
    }

    pub fn push(&mut self, x: T) {
        if self.seen.is_multiple_of(self.stride) {
            self.items.push(x);
            if self.items.len() >= self.cap {
                let mut i = 0;
                self.items.retain(|_| {
                    i += 1;
                    (i - 1) % 2 == 0
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }

    pub fn items(&self) -> &[T] {
        &self.items
    }

    /// One kept item per this many pushed.
    pub fn stride(&self) -> u64 {
        self.stride
    }
}

/// Maximum and sum of squares.
#[derive(Clone, Copy, Debug, Default)]
struct Stat {
    max: f64,
    sumsq: f64,
}

impl Stat {
    fn add(&mut self, x: f64) {
        self.max = self.max.max(x);
        self.sumsq += x.powi(2);
    }

    fn of(&self, n: u64) -> ErrorStat {
        ErrorStat {
            max: self.max,
            rms: (self.sumsq / n.max(1) as f64).sqrt(),
        }
    }
}

/// The four errors the ultimate window reports.
const ERRORS: [fn(&Derived) -> f64; 4] = [
    |d| d.position_error,
    |d| d.rotation_error,
    |d| d.estimation_position_error,
    |d| d.estimation_rotation_error,
];

/// ∫ uᵀν dt against ΔV (the free camera's passivity, eq. 29).
#[derive(Clone, Copy, Debug, Default)]
struct Passivity {
    integral: f64,
    worst: f64,
}

/// One row kept for the plots, with its index among the rows.
#[derive(Clone, Copy, Debug)]
pub struct Plotted {
    pub index: u64,
    pub row: Row,
    pub derived: Derived,
}

/// Everything the report needs from the rows of a run, updated one row at a time.
#[derive(Clone, Debug)]
pub struct Accumulator {
    omega: Option<(f64, f64)>,
    /// The first tick of the ultimate window: the last quarter of the scheduled run.
    window_start: u64,
    n: u64,
    first: Option<Derived>,
    prev: Option<(Row, Derived)>,
    last_outside: Option<u64>,
    outside: u64,
    w_up_outside: u64,
    window: [Stat; 4],
    norm_x_window_max: f64,
    window_n: u64,
    passivity: Option<Passivity>,
    holds: u64,
    /// Rows whose ‖x‖ is not finite (a diverged run), and the first of them.
    nonfinite: u64,
    first_nonfinite: Option<u64>,
    state_failure: Option<StateFailure>,
    vision: VisionAccount,
    frames: u64,
    pub plot: Decimated<Plotted>,
    pub frame_plot: Decimated<FrameRecord>,
}

impl Accumulator {
    pub fn new(scenario: &Scenario) -> Self {
        let scheduled = scenario.ticks + 1;
        Self {
            omega: uub_radius(scenario),
            window_start: ((1.0 - ULTIMATE_WINDOW) * scheduled as f64) as u64,
            n: 0,
            first: None,
            prev: None,
            last_outside: None,
            outside: 0,
            w_up_outside: 0,
            window: [Stat::default(); 4],
            norm_x_window_max: 0.0,
            window_n: 0,
            passivity: scenario.arm.is_none().then(Passivity::default),
            holds: 0,
            nonfinite: 0,
            first_nonfinite: None,
            state_failure: None,
            vision: VisionAccount::default(),
            frames: 0,
            plot: Decimated::new(PLOT_POINTS),
            frame_plot: Decimated::new(PLOT_POINTS),
        }
    }

    /// Adds the next row (in tick order) and returns what was derived from it.
    pub fn push(&mut self, scenario: &Scenario, row: &Row) -> Derived {
        let d = derive(scenario, row);
        self.push_derived(scenario, row, &d);
        d
    }

    /// [`Accumulator::push`] with the derived quantities already computed.
    pub fn push_derived(&mut self, scenario: &Scenario, row: &Row, derived: &Derived) {
        let i = self.n;
        if !derived.norm_x.is_finite() {
            self.nonfinite += 1;
            self.first_nonfinite.get_or_insert(row.tick);
        }
        if self.state_failure.is_none() {
            self.state_failure = state_failure(scenario, row);
        }
        if let Some((omega, _)) = self.omega {
            if let Some((_, p)) = &self.prev
                && p.norm_x > omega
            {
                self.outside += 1;
                if derived.w >= p.w {
                    self.w_up_outside += 1;
                }
            }
            if derived.norm_x > omega {
                self.last_outside = Some(i);
            }
        }
        if let (Some(pas), Some((prow, pd)), Some(first)) =
            (self.passivity.as_mut(), &self.prev, &self.first)
        {
            // u held over the tick, ν by the trapezoid rule.
            let next = Row {
                u_c: prow.u_c,
                u_e: prow.u_e,
                ..*row
            };
            let u_nu_end = derive(scenario, &next).u_nu;
            pas.integral += 0.5 * (pd.u_nu + u_nu_end) * scenario.period_s;
            pas.worst = pas.worst.max((derived.v - first.v - pas.integral).abs());
        }
        if row.tick >= self.window_start {
            for (st, f) in self.window.iter_mut().zip(ERRORS) {
                st.add(f(derived));
            }
            self.norm_x_window_max = self.norm_x_window_max.max(derived.norm_x);
            self.window_n += 1;
        }
        if u32::from(row.mode) != runtime::contract::ControllerMode::Track.code() {
            self.holds += 1;
        }
        self.vision.push(row, derived, scenario.period_s);
        if self.first.is_none() {
            self.first = Some(*derived);
        }
        self.plot.push(Plotted {
            index: i,
            row: *row,
            derived: *derived,
        });
        self.prev = Some((*row, *derived));
        self.n += 1;
    }

    pub fn push_frame(&mut self, f: FrameRecord) {
        self.frames += 1;
        self.frame_plot.push(f);
    }

    pub fn rows(&self) -> u64 {
        self.n
    }

    pub fn last(&self) -> Option<&Derived> {
        self.prev.as_ref().map(|(_, d)| d)
    }

    /// The ultimate window's statistics and max ‖x‖, and how they were taken. A run that
    /// ended before the last quarter of its schedule is judged on the last quarter of what
    /// ran, from the plotted samples.
    fn window(&self) -> ([ErrorStat; 4], f64, String) {
        let pct = ULTIMATE_WINDOW * 100.0;
        if self.window_n > 0 || self.n == 0 {
            let stats = self.window.map(|st| st.of(self.window_n));
            return (
                stats,
                self.norm_x_window_max,
                format!("last {pct}% of the run"),
            );
        }
        let start = ((1.0 - ULTIMATE_WINDOW) * self.n as f64) as u64;
        let kept: Vec<&Plotted> = self
            .plot
            .items()
            .iter()
            .filter(|p| p.index >= start)
            .collect();
        let mut st = [Stat::default(); 4];
        let mut nx: f64 = 0.0;
        for p in &kept {
            for (s, f) in st.iter_mut().zip(ERRORS) {
                s.add(f(&p.derived));
            }
            nx = nx.max(p.derived.norm_x);
        }
        (
            st.map(|s| s.of(kept.len() as u64)),
            nx,
            format!(
                "last {pct}% of the {} ticks that ran (the run ended before the last {pct}% of its schedule; from every {}th tick)",
                self.n,
                self.plot.stride()
            ),
        )
    }

    /// The summary of what was pushed, with the facts the rows do not hold.
    /// Theorem 1's check: the state's norm over the window against ω, the settling time, W
    /// outside the ball; none without ω (a free camera) or rows.
    fn uub(&self, scenario: &Scenario, tail_max: f64, window: String) -> Option<UubCheck> {
        let (h, n) = (scenario.period_s, self.n);
        self.omega.filter(|_| n > 0).map(|(omega, lam)| {
            let settle = match self.last_outside {
                None => Some(0),
                Some(i) if i + 1 < n => Some(i + 1),
                Some(_) => None,
            };
            UubCheck {
                omega,
                lambda_min_q: lam,
                sum_eps_rho: scenario.arm.as_ref().map(|a| a.epsilon.dot(&a.rho)),
                norm_x_max_after_settle: tail_max,
                window,
                settle_time_s: settle.map(|i| i as f64 * h),
                // A run whose state went non-finite is not inside any ball (NaN compares
                // false, and a max over NaN would keep the finite part).
                held: self.nonfinite == 0 && tail_max <= omega,
                nonfinite_ticks: self.nonfinite,
                first_nonfinite_s: self.first_nonfinite.map(|t| t as f64 * h),
                ratio_to_omega: tail_max / omega,
                ticks_outside_ball: self.outside,
                w_not_decreasing_outside_ball: self.w_up_outside,
                norm_x_initial: self.first.map(|d| d.norm_x),
            }
        })
    }

    pub fn summary(&self, scenario: &Scenario, facts: &RunFacts) -> Summary {
        let h = scenario.period_s;
        let n = self.n;
        let last = self.last().copied();
        let converged = last.is_some_and(|d| {
            d.position_error <= scenario.spec.convergence.position_m
                && d.rotation_error <= scenario.spec.convergence.rotation_deg.to_radians()
        });
        let (stats, tail_max, window) = self.window();
        let uub = self.uub(scenario, tail_max, window.clone());
        let uub_held = uub.as_ref().map(|u| u.held);
        let passivity = match (&self.passivity, &self.first, &last) {
            (Some(p), Some(first), Some(last)) if n > 1 => Some(PassivityCheck {
                v_initial: first.v,
                v_final: last.v,
                delta_v: last.v - first.v,
                integral_u_nu: p.integral,
                max_abs_residual: p.worst,
            }),
            _ => None,
        };
        let parameters = super::parameters::check(scenario, facts.theta_hat.as_ref());
        let [pos, rot, est_pos, est_rot] = stats;
        let fin = |f: fn(&Derived) -> f64| last.map(|d| f(&d));
        let report = RunReport {
            scenario: scenario.spec.name.clone(),
            mode: facts.mode.clone(),
            duration_s: (n.saturating_sub(1)) as f64 * h,
            ticks: n,
            camera_frames: self.frames,
            camera: CameraCounts {
                accepted: facts.frames_accepted,
                rejected: facts.frames_rejected,
                dropped: facts.frames_dropped,
            },
            final_errors: FinalErrors {
                position_error_m: fin(|d| d.position_error),
                rotation_error_rad: fin(|d| d.rotation_error),
                estimation_position_error_m: fin(|d| d.estimation_position_error),
                estimation_rotation_error_rad: fin(|d| d.estimation_rotation_error),
                norm_x: fin(|d| d.norm_x),
                w: fin(|d| d.w),
            },
            ultimate: Ultimate {
                window,
                position_error_m: pos,
                rotation_error_rad: rot,
                estimation_position_error_m: est_pos,
                estimation_rotation_error_rad: est_rot,
            },
            converged,
            convergence: ConvergenceTargets {
                position_m: scenario.spec.convergence.position_m,
                rotation_deg: scenario.spec.convergence.rotation_deg,
            },
            uub,
            passivity,
            parameters,
            controller_hold_ticks: self.holds,
            state_failure: self.state_failure.clone(),
            vision: self
                .vision
                .report(h, self.prev.as_ref().map(|(r, _)| r.tick)),
            deadlines: facts.deadlines.clone(),
            safe_stop: facts.safe_stop,
            faults: facts.faults.clone(),
            processes: facts.processes.clone(),
            wall_time_s: facts.wall_time_s,
            sim_to_wall_ratio: (facts.wall_time_s > 0.0)
                .then(|| (n as f64 * h) / facts.wall_time_s),
        };
        let json = serde_json::to_value(&report).unwrap_or(Value::Null);
        Summary {
            json,
            report,
            converged,
            uub_held,
        }
    }
}

/// The plant's integration failed at this row's tick, or its joint state is not finite.
fn state_failure(scenario: &Scenario, row: &Row) -> Option<StateFailure> {
    let n = scenario.arm.as_ref().map_or(0, |a| a.truth.dof());
    let failed = row.flags & runtime::contract::flags::INTEGRATION_FAILED != 0;
    let bad = (0..n).find(|&j| !(row.q[j].is_finite() && row.qd[j].is_finite()));
    if !failed && bad.is_none() {
        return None;
    }
    let joint = bad.unwrap_or_else(|| {
        (0..n)
            .max_by(|&a, &b| row.qd[a].abs().total_cmp(&row.qd[b].abs()))
            .unwrap_or(0)
    });
    Some(StateFailure {
        tick: row.tick,
        time_s: row.tick as f64 * scenario.period_s,
        what: if failed {
            "integration failed"
        } else {
            "non-finite state"
        }
        .into(),
        joint: joint + 1,
        q_rad: row.q[joint],
        qd_rad_s: row.qd[joint],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// puma-eye-in-hand cut to 0.1 s.
    fn short_run() -> Scenario {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/puma-eye-in-hand.toml"
        );
        Scenario::load(std::path::Path::new(path))
            .unwrap()
            .with_duration(0.1)
            .unwrap()
    }

    /// A row at the goal with every ξ at `xi`.
    fn at_goal(s: &Scenario, tick: u64, xi: f64) -> Row {
        Row {
            tick,
            q: s.arm.as_ref().unwrap().q0,
            qd: model::robot::JointVector::zeros(),
            command: model::robot::JointVector::zeros(),
            truth: s.goal,
            estimate: s.goal,
            u_c: nalgebra::Vector6::zeros(),
            u_e: nalgebra::Vector6::zeros(),
            xi: model::robot::JointVector::repeat(xi),
            mode: 0,
            flags: 0,
            vision: 0,
            age_ticks: 0,
            reinitialisations: 0,
            w_theta: 0.0,
        }
    }

    /// A run whose state went NaN at the end never has Theorem 1 held: before, the window's
    /// max skipped the NaN rows and reported the finite part inside the ball.
    #[test]
    fn a_diverged_run_does_not_hold_theorem_1() {
        let s = short_run();
        let at_goal = |tick: u64, xi: f64| at_goal(&s, tick, xi);
        for diverged in [false, true] {
            let mut acc = Accumulator::new(&s);
            for k in 0..=s.ticks {
                let xi = if diverged && k >= 90 { f64::NAN } else { 0.0 };
                acc.push(&s, &at_goal(k, xi));
            }
            let sum = acc.summary(&s, &RunFacts::default());
            let u = sum.report.uub.as_ref().unwrap();
            assert_eq!(u.held, !diverged, "{u:?}");
            assert_eq!(u.nonfinite_ticks, if diverged { 11 } else { 0 });
            assert_eq!(
                super::super::text(&sum)
                    .contains("is not finite on 11 ticks, the first at 0.090 s"),
                diverged
            );
        }
    }

    /// The report names the first tick at which the plant's integration failed (its flag) or
    /// its state went non-finite, the joint and its values; a clean run has none.
    #[test]
    fn the_first_state_failure_is_named_with_its_tick_and_joint() {
        let s = short_run();
        let at_goal = |tick: u64, xi: f64| at_goal(&s, tick, xi);
        for case in ["clean", "integration", "nan"] {
            let mut acc = Accumulator::new(&s);
            for k in 0..=s.ticks {
                let mut row = at_goal(k, 0.0);
                if k >= 4 {
                    match case {
                        "integration" => {
                            row.flags |= runtime::contract::flags::INTEGRATION_FAILED;
                            row.qd[5] = 1e15;
                        }
                        "nan" => row.q[2] = f64::NAN,
                        _ => {}
                    }
                }
                acc.push(&s, &row);
            }
            let sum = acc.summary(&s, &RunFacts::default());
            let failure = sum.report.state_failure.clone();
            let text = super::super::text(&sum);
            match case {
                "clean" => assert!(failure.is_none() && !text.contains("state:"), "{text}"),
                "integration" => {
                    let f = failure.unwrap();
                    assert_eq!(
                        (f.tick, f.joint, f.what.as_str()),
                        (4, 6, "integration failed")
                    );
                    assert!(
                        text.contains(
                            "state: integration failed first at tick 4 (0.004 s): joint 6"
                        ),
                        "{text}"
                    );
                }
                _ => {
                    let f = failure.unwrap();
                    assert_eq!(
                        (f.tick, f.joint, f.what.as_str()),
                        (4, 3, "non-finite state")
                    );
                }
            }
        }
    }

    #[test]
    fn decimation_keeps_every_stride_th_item_and_at_most_the_cap() {
        let mut d = Decimated::new(8);
        for i in 0..1000u64 {
            d.push(i);
            assert!(d.items().len() < 8);
        }
        let s = d.stride();
        assert!(s >= 128, "stride {s}");
        for (j, x) in d.items().iter().enumerate() {
            assert_eq!(*x, j as u64 * s, "item {j}");
        }
    }
}
