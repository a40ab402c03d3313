//! The plant's safe stop as a state machine: what answered each tick (a torque, a miss)
//! moves it, and while it is engaged the robot is held by gravity compensation and joint
//! damping instead of the torques that answer the ticks. The `plant` process and the
//! in-process run (`bench sim`) both drive it.

use crate::stepper::{Body, PlantStepper};
use model::robot::JointVector;
use runtime::contract::{ControllerMode, TorqueCommand};

/// Why the plant entered its safe stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// The run was stopped before its end (STOP, a signal): a stop in order.
    Stop,
    /// A torque that answered a tick was not finite; it was never integrated.
    NonFiniteTorque,
    /// A torque command for an arm of another number of joints (its `n`).
    WrongJointCount,
    /// `safe_stop_after` consecutive ticks without a torque in time.
    TorqueMisses,
    /// Lockstep waited for a torque that never came (the controller is gone).
    NoTorqueInLockstep,
    /// The controller held for vision lost (`ControllerMode::VisionHold`) on
    /// `vision.safe_stop_after_s` worth of consecutive ticks.
    VisionLost,
}

impl Cause {
    /// As the plant's summary (`safe_stop_cause`) and messages spell it.
    pub fn name(self) -> &'static str {
        match self {
            Cause::Stop => "stop",
            Cause::NonFiniteTorque => "non-finite torque",
            Cause::WrongJointCount => "torque for another number of joints",
            Cause::TorqueMisses => "torque misses",
            Cause::NoTorqueInLockstep => "no torque in lockstep",
            Cause::VisionLost => "vision lost",
        }
    }
}

/// What to do with a torque that answered a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Answer {
    /// Apply it (zero beyond the arm's joints).
    Apply(JointVector),
    /// Keep holding: the safe stop is engaged.
    Hold,
    /// It engaged the safe stop now (a non-finite torque, or one for another arm).
    Engaged(Cause),
}

/// The safe stop's state.
#[derive(Clone, Debug)]
pub struct SafeStop {
    /// Consecutive misses that engage it.
    after: u64,
    consecutive: u64,
    engaged: bool,
    /// Why it was last engaged.
    cause: Option<Cause>,
    /// How often it was engaged, and left on RESUME.
    pub entries: u64,
    pub resumes: u64,
    hold_damping: JointVector,
    /// Consecutive vision-hold torques that engage it, and those counted so far.
    vision_after: u64,
    vision_holds: u64,
}

impl SafeStop {
    /// Engages after `after` consecutive misses, or `vision_after` consecutive torques made
    /// by the controller's vision hold; holds with damping `hold_damping` (N m s/rad).
    pub fn new(after: u64, vision_after: u64, hold_damping: JointVector) -> Self {
        Self {
            after,
            consecutive: 0,
            engaged: false,
            cause: None,
            entries: 0,
            resumes: 0,
            hold_damping,
            vision_after,
            vision_holds: 0,
        }
    }

    /// The consecutive vision-hold torques counted so far.
    pub fn vision_holds(&self) -> u64 {
        self.vision_holds
    }

    pub fn engaged(&self) -> bool {
        self.engaged
    }

    /// Why it was last engaged (it may have been left since).
    pub fn cause(&self) -> Option<Cause> {
        self.cause
    }

    /// Consecutive misses counted so far.
    pub fn consecutive_misses(&self) -> u64 {
        self.consecutive
    }

    /// Engages for `cause` unless engaged already; true if it engaged now.
    pub fn engage(&mut self, cause: Cause) -> bool {
        if self.engaged {
            return false;
        }
        self.engaged = true;
        self.entries += 1;
        self.cause = Some(cause);
        true
    }

    /// A torque answered the tick in time, for a robot of `n` joints (the free camera's
    /// six velocities): one for another `n`, or not finite in its first `n`, is refused.
    pub fn on_torque(&mut self, t: &TorqueCommand, n: usize) -> Answer {
        self.consecutive = 0;
        if t.mode == ControllerMode::VisionHold.code() {
            self.vision_holds += 1;
        } else {
            self.vision_holds = 0;
        }
        let refused = if t.n as usize != n {
            Some(Cause::WrongJointCount)
        } else if !t.tau[..n].iter().all(|x| x.is_finite()) {
            Some(Cause::NonFiniteTorque)
        } else if self.vision_holds >= self.vision_after {
            Some(Cause::VisionLost)
        } else {
            None
        };
        if let Some(cause) = refused
            && self.engage(cause)
        {
            return Answer::Engaged(cause);
        }
        if self.engaged || refused.is_some() {
            Answer::Hold
        } else {
            Answer::Apply(JointVector::from_fn(
                |j, _| if j < n { t.tau[j] } else { 0.0 },
            ))
        }
    }

    /// No torque answered the tick in time; `counts` is false during the warm-up, whose misses
    /// do not lead to the safe stop. True if the misses engaged it now.
    pub fn on_miss(&mut self, counts: bool) -> bool {
        if counts {
            self.consecutive += 1;
        }
        self.consecutive >= self.after && self.engage(Cause::TorqueMisses)
    }

    /// RESUME: leaves the safe stop (unless `stopping`); true if it left it now.
    pub fn resume(&mut self, stopping: bool) -> bool {
        if !self.engaged || stopping {
            return false;
        }
        self.engaged = false;
        self.consecutive = 0;
        self.vision_holds = 0;
        self.resumes += 1;
        true
    }

    /// Whether the plant's own checks put it in the safe stop and it ended there (a stop it
    /// was given ends there too, as it should, and is not a failure).
    pub fn ended_failed(&self) -> bool {
        self.engaged && self.cause != Some(Cause::Stop)
    }

    /// The torque that holds the robot: gravity compensation of the true arm and joint
    /// damping; zero for the free camera.
    pub fn hold_torque(&self, plant: &PlantStepper) -> JointVector {
        match &plant.body {
            Body::Arm(a) => {
                let st = a.state();
                let g = a
                    .model()
                    .kinematics(&st.q)
                    .map(|kin| kin.gravity())
                    .unwrap_or_default();
                g - self.hold_damping.component_mul(&st.qd)
            }
            Body::Free(_) => JointVector::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn machine() -> SafeStop {
        SafeStop::new(3, 4, JointVector::repeat(2.0))
    }

    /// A command of `n` joints, each `x`.
    fn torque(n: usize, x: f64) -> TorqueCommand {
        TorqueCommand {
            tau: std::array::from_fn(|j| if j < n { x } else { 0.0 }),
            n: n as u32,
            ..Default::default()
        }
    }

    fn ones(n: usize) -> JointVector {
        JointVector::from_fn(|j, _| if j < n { 1.0 } else { 0.0 })
    }

    #[test]
    fn misses_engage_after_the_set_number_and_a_torque_in_time_resets_the_count() {
        let mut s = machine();
        assert!(!s.on_miss(true));
        assert!(!s.on_miss(true));
        assert_eq!(s.on_torque(&torque(6, 1.0), 6), Answer::Apply(ones(6)));
        assert_eq!(s.consecutive_misses(), 0);
        assert!(!s.on_miss(true));
        assert!(!s.on_miss(true));
        assert!(s.on_miss(true));
        assert!(s.engaged());
        assert_eq!(s.cause(), Some(Cause::TorqueMisses));
        // Engaged: further misses do not engage again, torques are not applied.
        assert!(!s.on_miss(true));
        assert_eq!(s.on_torque(&torque(6, 1.0), 6), Answer::Hold);
        assert_eq!(s.entries, 1);
        assert!(s.ended_failed());
    }

    #[test]
    fn warm_up_misses_do_not_count() {
        let mut s = machine();
        for _ in 0..10 {
            assert!(!s.on_miss(false));
        }
        assert!(!s.engaged());
    }

    #[test]
    fn a_non_finite_torque_engages_at_once_and_is_never_applied() {
        let mut s = machine();
        let mut tau = torque(6, 0.5);
        tau.tau[3] = f64::NAN;
        assert_eq!(
            s.on_torque(&tau, 6),
            Answer::Engaged(Cause::NonFiniteTorque)
        );
        assert!(s.engaged());
        tau.tau[3] = f64::INFINITY;
        assert_eq!(s.on_torque(&tau, 6), Answer::Hold);
        assert_eq!(s.entries, 1);
    }

    /// A command for another arm (a client that believes the robot has 6 joints when it has
    /// 7) is refused at once, as a non-finite one is; entries beyond the arm's joints are
    /// ignored, never applied.
    #[test]
    fn a_torque_for_another_number_of_joints_is_refused_and_padding_is_ignored() {
        let mut s = machine();
        let mut t = torque(7, 1.0);
        t.tau[6] = 5.0;
        t.n = 6;
        assert_eq!(s.on_torque(&t, 7), Answer::Engaged(Cause::WrongJointCount));
        let mut s = machine();
        assert_eq!(s.on_torque(&t, 6), Answer::Apply(ones(6)));
        t.tau[6] = f64::NAN;
        assert_eq!(s.on_torque(&t, 6), Answer::Apply(ones(6)));
    }

    /// The controller's vision hold engages it after the set number of consecutive ticks;
    /// any other mode in between starts the count again.
    #[test]
    fn a_vision_hold_kept_up_engages_it() {
        let mut s = machine();
        let mut t = torque(6, 1.0);
        t.mode = ControllerMode::VisionHold.code();
        for _ in 0..3 {
            assert_eq!(s.on_torque(&t, 6), Answer::Apply(ones(6)));
        }
        let mut track = t;
        track.mode = ControllerMode::Track.code();
        assert_eq!(s.on_torque(&track, 6), Answer::Apply(ones(6)));
        for _ in 0..3 {
            assert_eq!(s.on_torque(&t, 6), Answer::Apply(ones(6)));
        }
        assert_eq!(s.vision_holds(), 3);
        assert_eq!(s.on_torque(&t, 6), Answer::Engaged(Cause::VisionLost));
        assert!(s.ended_failed());
        assert_eq!(s.on_torque(&track, 6), Answer::Hold);
        assert!(s.resume(false));
        assert_eq!(s.on_torque(&t, 6), Answer::Apply(ones(6)));
    }

    #[test]
    fn resume_leaves_it_unless_stopping_and_a_stop_is_not_a_failure() {
        let mut s = machine();
        assert!(!s.resume(false), "nothing to leave");
        s.engage(Cause::NoTorqueInLockstep);
        assert!(!s.resume(true), "stopping keeps the safe stop");
        assert!(s.resume(false));
        assert!(!s.engaged());
        assert_eq!((s.entries, s.resumes), (1, 1));
        assert!(s.engage(Cause::Stop));
        assert!(!s.engage(Cause::TorqueMisses), "engaged already");
        assert_eq!(s.cause(), Some(Cause::Stop));
        assert!(!s.ended_failed());
    }
}
