//! The plant as one node of the loop: what the `plant` binary wraps, and what the in-process
//! run calls, so both compute the same thing in the same order.

use crate::{Arm, ArmConfig, Camera, CameraConfig, Frame, FreeCamera, PlantFlags};
use model::robot::JointVector;
use model::se3::RigidMotion;
use nalgebra::Vector6;
use runtime::faults::{CameraFault, FaultKind};
use runtime::scenario::Scenario;

#[derive(Clone, Debug)]
pub enum Body {
    Arm(Arm),
    Free(FreeCamera),
}

/// What the plant knows at a tick: the joint state it publishes, and the ground truth it
/// publishes for reports only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantOutput {
    pub tick: u64,
    /// Joint angles and rates (zero for the free camera).
    pub q: JointVector,
    pub qd: JointVector,
    /// g_wc and the true relative pose g_co.
    pub camera_pose: RigidMotion,
    pub relative_pose: RigidMotion,
    /// The torque (or, free camera, the body velocity in the first six entries) applied over
    /// the last period.
    pub applied: JointVector,
    pub flags: PlantFlags,
}

#[derive(Clone, Debug)]
pub struct PlantStepper {
    pub body: Body,
    pub camera: Camera,
    target_pose: RigidMotion,
    /// The `move-target` faults still to come, by tick, each with the target's pose after it.
    target_moves: Vec<(u64, RigidMotion)>,
    period_s: f64,
    tick: u64,
    applied: JointVector,
    flags: PlantFlags,
}

impl PlantStepper {
    pub fn from_scenario(scenario: &Scenario) -> Self {
        let c = &scenario.spec.camera;
        let camera = Camera::new(CameraConfig {
            intrinsics: scenario.intrinsics,
            target: scenario.target,
            target_pose: scenario.target_pose,
            rate_hz: c.rate_hz,
            period_s: scenario.period_s,
            latency_ticks: scenario.latency_ticks(),
            noise_px: c.noise_px,
            quantisation_px: c.quantisation_px,
            frame_dropout: c.frame_dropout,
            point_dropout: c.point_dropout,
            seed: c.seed,
        });
        let mut camera = camera;
        let h = scenario.period_s;
        camera.set_faults(CameraFault::of(&scenario.spec.faults, h));
        let body = match &scenario.arm {
            Some(arm) => Body::Arm(Arm::new(
                ArmConfig {
                    truth: arm.truth,
                    period_s: scenario.period_s,
                    substeps: scenario.substeps,
                    coulomb_friction: scenario.spec.plant.coulomb_friction,
                    torque_limit: arm.torque_limit,
                },
                arm.q0,
            )),
            None => Body::Free(FreeCamera::new(scenario.initial_camera)),
        };
        // Each move shifts the target along its own x axis and turns it about its z axis from
        // where the moves before it left it; the list is in the order they happen, the next
        // one last.
        let mut moves: Vec<&runtime::faults::FaultSpec> = scenario
            .spec
            .faults
            .iter()
            .filter(|f| f.kind == FaultKind::MoveTarget)
            .collect();
        moves.sort_by_key(|f| f.tick(h));
        let mut pose = scenario.target_pose;
        let mut target_moves: Vec<(u64, RigidMotion)> = moves
            .iter()
            .map(|f| {
                let turn = nalgebra::Rotation3::from_axis_angle(
                    &nalgebra::Vector3::z_axis(),
                    f.turn().to_radians(),
                );
                pose = pose.compose(&RigidMotion::new(
                    nalgebra::Vector3::new(f.shift(), 0.0, 0.0),
                    turn.into_inner(),
                ));
                (f.tick(h), pose)
            })
            .collect();
        target_moves.reverse();
        Self {
            body,
            camera,
            target_pose: scenario.target_pose,
            target_moves,
            period_s: scenario.period_s,
            tick: 0,
            applied: JointVector::zeros(),
            flags: PlantFlags::default(),
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The entries of a command: the arm's joints, or the free camera's six velocities.
    pub fn dof(&self) -> usize {
        match &self.body {
            Body::Arm(a) => a.model().dof(),
            Body::Free(_) => 6,
        }
    }

    /// The state at the current tick, and the camera frame published at it, if any.
    pub fn output(&mut self) -> (PlantOutput, Option<Frame>) {
        while let Some(&(at, pose)) = self.target_moves.last()
            && at <= self.tick
        {
            self.target_pose = pose;
            self.camera.move_target(pose);
            self.target_moves.pop();
        }
        let (q, qd, camera_pose) = match &self.body {
            Body::Arm(a) => {
                // The state is finite by construction (the arm never integrates a NaN), so
                // kinematics cannot fail; fall back to the origin rather than panic.
                let g = a.camera_pose().unwrap_or_default();
                (a.state().q, a.state().qd, g)
            }
            Body::Free(f) => (JointVector::zeros(), JointVector::zeros(), *f.pose()),
        };
        let frame = self.camera.tick(self.tick, &camera_pose);
        let out = PlantOutput {
            tick: self.tick,
            q,
            qd,
            camera_pose,
            relative_pose: crate::relative_pose(&camera_pose, &self.target_pose),
            applied: self.applied,
            flags: PlantFlags {
                frame: frame.is_some(),
                ..self.flags
            },
        };
        (out, frame)
    }

    /// Holds `command` (the joint torque, or for the free camera its body velocity) over one
    /// period and advances to the next tick.
    pub fn advance(&mut self, command: &JointVector) -> PlantFlags {
        self.flags = match &mut self.body {
            Body::Arm(a) => {
                let f = a.step(command);
                self.applied = *a.applied_torque();
                f
            }
            Body::Free(c) => {
                let u = Vector6::from_fn(|i, _| command[i]);
                c.step(&u, self.period_s);
                self.applied = JointVector::from_fn(|j, _| if j < 6 { u[j] } else { 0.0 });
                PlantFlags::default()
            }
        };
        self.tick += 1;
        self.flags
    }
}
