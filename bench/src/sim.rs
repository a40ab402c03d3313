//! The closed loop in one process, as fast as the machine allows: plant, observer and
//! controller nodes called in the order the processes run them (DESIGN.md, data flow).

use controller::{ControllerInput, ControllerStepper};
use executive::report::{self, Derived, FrameRecord, Row, RunFacts, Summary};
use observer::{FrameInput, ObserverStepper};
use plant::PlantStepper;
use plant::safety::{Answer, SafeStop};
use runtime::scenario::Scenario;
use std::time::Instant;

/// A finished in-process run.
pub struct SimRun {
    pub rows: Vec<Row>,
    pub frames: Vec<FrameRecord>,
    /// The controller's output at every tick (Yᵀξ, u_s, q̇_r, q̈_r, ...).
    pub telemetry: Vec<controller::ControllerOutput>,
    pub facts: RunFacts,
    /// The largest residual RMS of any frame (pixels).
    pub max_residual_px: f64,
}

/// Runs the scenario for its duration (ticks 0..=N).
pub fn run(scenario: &Scenario) -> SimRun {
    let mut plant = PlantStepper::from_scenario(scenario);
    let mut obs = ObserverStepper::from_scenario(scenario);
    let mut ctrl = ControllerStepper::from_scenario(scenario);
    let n = scenario.ticks as usize + 1;
    let mut rows = Vec::with_capacity(n);
    let mut telemetry = Vec::with_capacity(n);
    let mut frames =
        Vec::with_capacity((scenario.spec.camera.rate_hz * scenario.spec.duration_s) as usize + 2);
    let mut last_u_c = nalgebra::Vector6::zeros();
    // The plant's safe stop, as the plant process drives it: no torque is ever late here,
    // but a non-finite one is held off the robot just the same.
    let mut safety = SafeStop::new(
        u64::from(scenario.spec.deadlines.safe_stop_after),
        scenario.vision_ticks().safe_stop_after,
        scenario
            .arm
            .as_ref()
            .map_or(model::robot::JointVector::zeros(), |a| a.hold_damping),
    );
    let start = Instant::now();
    for k in 0..=scenario.ticks {
        let (out, frame) = plant.output();
        let input = frame.as_ref().map(|f| FrameInput {
            seq: f.seq,
            capture_tick: f.capture_tick,
            features: &f.features,
        });
        let (est, _) = obs.on_tick(k, &out.q, &out.qd, &last_u_c, input.as_slice());
        let (cmd, tel) = ctrl.on_tick(&ControllerInput {
            q: out.q,
            qd: out.qd,
            estimate: est.pose,
            u_e: est.u_e,
            vision: est.vision,
        });
        if let Some(f) = frame {
            frames.push(FrameRecord {
                publish_tick: f.publish_tick,
                capture_tick: f.capture_tick,
                seq: f.seq,
                features: f.features,
            });
        }
        rows.push(Row {
            tick: k,
            q: out.q,
            qd: out.qd,
            command: cmd,
            truth: out.relative_pose,
            estimate: est.pose,
            u_c: tel.u_c,
            u_e: est.u_e,
            xi: tel.xi,
            mode: tel.mode as u8,
            // As the plant process publishes it: SAFE_STOP while the safe stop holds.
            flags: out.flags.bits()
                | if safety.engaged() {
                    runtime::contract::flags::SAFE_STOP
                } else {
                    0
                },
            vision: est.vision.code() as u8,
            age_ticks: est.age_ticks,
            reinitialisations: est.reinitialisations as u32,
            w_theta: report::parameters::storage_term(scenario, tel.theta_hat.as_slice()),
        });
        last_u_c = tel.u_c;
        telemetry.push(tel);
        if k < scenario.ticks {
            let command = runtime::contract::TorqueCommand {
                tau: cmd.into(),
                mode: tel.mode.code(),
                n: ctrl.dof() as u32,
                ..Default::default()
            };
            let tau = match safety.on_torque(&command, plant.dof()) {
                Answer::Apply(tau) => tau,
                Answer::Hold | Answer::Engaged(_) => safety.hold_torque(&plant),
            };
            plant.advance(&tau);
        }
    }
    let facts = facts(
        start.elapsed().as_secs_f64(),
        &obs,
        &plant,
        &safety,
        ctrl.theta_hat().and(telemetry.last().map(|t| t.theta_hat)),
    );
    SimRun {
        rows,
        frames,
        telemetry,
        facts,
        max_residual_px: obs.observer.max_residual_seen,
    }
}

/// What the in-process run knows besides its rows: the vision counts, the safe stop, θ̂.
fn facts(
    wall_time_s: f64,
    obs: &ObserverStepper,
    plant: &PlantStepper,
    safety: &SafeStop,
    theta_hat: Option<model::robot::Theta>,
) -> RunFacts {
    RunFacts {
        mode: "in-process".into(),
        frames_accepted: obs.observer.frames_accepted,
        frames_rejected: obs.observer.frames_rejected,
        frames_dropped: plant.camera.frames_dropped,
        deadlines: serde_json::json!({}),
        safe_stop: safety.engaged(),
        faults: vec![],
        processes: serde_json::json!({ "bench-sim": { "exit": 0 } }),
        wall_time_s,
        theta_hat,
    }
}

/// Derives the true errors of every row and summarises the run.
pub fn analyse(scenario: &Scenario, run: &SimRun) -> (Vec<Derived>, Summary) {
    let derived: Vec<Derived> = run
        .rows
        .iter()
        .map(|r| report::derive(scenario, r))
        .collect();
    let summary = report::summarise(scenario, &run.rows, &derived, &run.frames, &run.facts);
    (derived, summary)
}

/// The same scenario without the parameter update (the robust law on θ0), if it had one.
pub fn without_adaptation(scenario: &Scenario) -> Option<Scenario> {
    let mut n = scenario.clone();
    n.arm.as_mut()?.adaptation.take()?;
    if let Some(a) = n.spec.controller.adaptation.as_mut() {
        a.enabled = false;
    }
    Some(n)
}

/// The same scenario with the robust term off (the nominal law (38) with u_s = 0).
pub fn without_robust_term(scenario: &Scenario) -> Option<Scenario> {
    let mut n = scenario.clone();
    let arm = n.arm.as_mut()?;
    if !arm.robust {
        return None;
    }
    arm.robust = false;
    n.spec.controller.robust = Some(false);
    Some(n)
}

/// The three nodes part-way through a run, for measuring a step on a state mid-manoeuvre.
pub struct MidRun {
    pub plant: PlantStepper,
    pub observer: ObserverStepper,
    pub controller: ControllerStepper,
    /// The controller's input and its command at the last tick.
    pub input: ControllerInput,
    pub command: model::robot::JointVector,
    pub u_c: nalgebra::Vector6<f64>,
    /// The last camera frame published.
    pub frame: Option<plant::Frame>,
}

/// Runs the loop for `ticks` ticks (at least one) and stops there.
pub fn mid_run(scenario: &Scenario, ticks: u64) -> MidRun {
    let mut plant = PlantStepper::from_scenario(scenario);
    let mut observer = ObserverStepper::from_scenario(scenario);
    let mut controller = ControllerStepper::from_scenario(scenario);
    let mut u_c = nalgebra::Vector6::zeros();
    let mut frame = None;
    let mut last = None;
    for k in 0..ticks.max(1) {
        let (out, f) = plant.output();
        if f.is_some() {
            frame = f;
        }
        let fi = f.as_ref().map(|f| FrameInput {
            seq: f.seq,
            capture_tick: f.capture_tick,
            features: &f.features,
        });
        let (est, _) = observer.on_tick(k, &out.q, &out.qd, &u_c, fi.as_slice());
        let input = ControllerInput {
            q: out.q,
            qd: out.qd,
            estimate: est.pose,
            u_e: est.u_e,
            vision: est.vision,
        };
        let (cmd, tel) = controller.on_tick(&input);
        u_c = tel.u_c;
        last = Some((input, cmd));
        plant.advance(&cmd);
    }
    let (input, command) = last.unwrap_or_else(|| unreachable!("at least one tick ran"));
    MidRun {
        plant,
        observer,
        controller,
        input,
        command,
        u_c,
        frame,
    }
}
