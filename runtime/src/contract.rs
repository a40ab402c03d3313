//! The sample contract between the processes: fixed-size, `#[repr(C)]`, zero-copy samples,
//! each with a versioned type name, a sequence number and a CLOCK_MONOTONIC publish time.
//! Defined once, here; any client that mirrors these layouts (same type names, sizes and
//! alignments) and uses iceoryx2 0.10 can take part (see `examples/python/`).

use iceoryx2::prelude::ZeroCopySend;

pub mod spec;

/// Bumped whenever a layout changes; part of every type name.
pub const CONTRACT_VERSION: u32 = 6;

/// The length of every joint array: the largest arm ([`model::robot::NJ`]); a run's arm of
/// `n` joints fills the first `n` entries and leaves the rest zero.
pub const JOINTS: usize = model::robot::NJ;
/// The length of θ-sized arrays (12 per joint, [`JOINTS`] joints).
pub const PARAMETERS: usize = model::robot::NP;

/// Capacity of a camera frame.
pub const MAX_FEATURES: usize = 16;

/// `JointState.flags` bits.
pub mod flags {
    /// The plant is in its safe stop (gravity compensation plus joint damping).
    pub const SAFE_STOP: u32 = 1 << 0;
    /// A commanded torque was clipped to its limit in the last period.
    pub const TORQUE_SATURATED: u32 = 1 << 1;
    /// A joint is outside its limits.
    pub const JOINT_LIMIT: u32 = 1 << 2;
    /// The last torque command was not finite and was refused.
    pub const TORQUE_REJECTED: u32 = 1 << 3;
    /// The torque for the last tick missed its deadline; the previous one was held.
    pub const TORQUE_MISSED: u32 = 1 << 4;
    /// The last state of the run: no further ticks follow.
    pub const FINAL: u32 = 1 << 5;
    /// The dynamics could not be evaluated; the state was held.
    pub const INTEGRATION_FAILED: u32 = 1 << 6;
    /// A camera frame was published at this tick, just before this state. On one host it is
    /// there when the state is; across a link the two may arrive in either order, so a
    /// lockstep observer waits for it.
    pub const FRAME: u32 = 1 << 7;
}

/// Plant → everyone, every tick: the joint state at t_k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::JointState::v6")]
pub struct JointState {
    /// The tick k.
    pub seq: u64,
    /// CLOCK_MONOTONIC time of publication (ns).
    pub publish_ns: u64,
    /// t_k = k h (ns since the start of the run).
    pub t_ns: u64,
    /// Joint angles (rad) and rates (rad/s), in the robot's joint frames (the Puma's: DH
    /// convention of puma560.md; a URDF arm's: its joints' own); the first `n` are the arm's.
    pub q: [f64; JOINTS],
    pub qd: [f64; JOINTS],
    /// The torque applied over [t_{k−1}, t_k] (N m); for the free camera its body velocity.
    pub applied: [f64; JOINTS],
    /// [`flags`] bits.
    pub flags: u32,
    /// The number of joints n of the arm (6 for the free camera's body velocity).
    pub n: u32,
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

/// Plant → observer, at the camera's rate: one frame's image features.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::CameraFrame::v6")]
pub struct CameraFrame {
    /// Capture counter; gaps are lost frames.
    pub seq: u64,
    pub publish_ns: u64,
    /// The tick and CLOCK_MONOTONIC time at which the image was taken.
    pub capture_tick: u64,
    pub capture_ns: u64,
    /// Number of target points (the first `n` entries are meaningful).
    pub n: u32,
    pub _reserved: u32,
    /// Per point: 0 visible, 1 behind the camera, 2 outside the image, 3 dropped.
    pub visibility: [u8; MAX_FEATURES],
    /// Pixel coordinates (u, v) per point.
    pub features: [[f64; 2]; MAX_FEATURES],
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

impl Default for CameraFrame {
    fn default() -> Self {
        Self {
            seq: 0,
            publish_ns: 0,
            capture_tick: 0,
            capture_ns: 0,
            n: 0,
            _reserved: 0,
            visibility: [0; MAX_FEATURES],
            features: [[0.0; 2]; MAX_FEATURES],
            sample: 0,
        }
    }
}

/// Observer → controller, every tick: the estimate (p̄, R̄) of g_co and u_e.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::PoseEstimate::v6")]
pub struct PoseEstimate {
    /// The tick k this estimate is for.
    pub seq: u64,
    pub publish_ns: u64,
    /// p̄ (m) and R̄ (row-major), the target in the camera frame.
    pub p: [f64; 3],
    pub r: [f64; 9],
    /// u_e = K_e y, held since the last accepted frame.
    pub u_e: [f64; 6],
    /// The last accepted frame's sequence number, −1 before the first.
    pub frame_seq: i64,
    /// Its capture time (ns), 0 before the first.
    pub frame_capture_ns: u64,
    /// Frames accepted and rejected so far.
    pub frames_accepted: u64,
    pub frames_rejected: u64,
    /// The estimate's age: time since the capture of the last accepted frame (ns; since tick
    /// 0 before the first), counted in ticks of the plant's clock.
    pub vision_age_ns: u64,
    /// A [`VisionState`] code.
    pub vision: u32,
    /// How often the estimate was re-initialised from a frame (a pose from its points).
    pub reinitialisations: u32,
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

/// Controller → plant, every tick: the command that answers JointState `seq`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::TorqueCommand::v6")]
pub struct TorqueCommand {
    /// The tick k this answers.
    pub seq: u64,
    pub publish_ns: u64,
    /// Joint torques (N m), the first `n` the arm's, the rest zero; for the free camera, its
    /// body velocity [v; ω].
    pub tau: [f64; JOINTS],
    /// A [`ControllerMode`] code.
    pub mode: u32,
    /// The number of joints n the command is for (the plant refuses another).
    pub n: u32,
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

/// Controller → recorder, every tick: the robust law's internals.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::ControllerTelemetry::v6")]
pub struct ControllerTelemetry {
    pub seq: u64,
    pub publish_ns: u64,
    pub u_c: [f64; 6],
    pub e_c: [f64; 6],
    pub xi: [f64; JOINTS],
    pub qd_r: [f64; JOINTS],
    pub qdd_r: [f64; JOINTS],
    /// u_s of eq. (44), 12 components per joint.
    pub u_s: [f64; PARAMETERS],
    /// The parameters τ was computed with: θ0, or the update's θ̂ (`[controller.adaptation]`),
    /// in θ's layout (12 per joint).
    pub theta_hat: [f64; PARAMETERS],
    pub jacobian_condition: f64,
    /// Time from JointState k's publication to this sample (ns), and the step's compute time.
    pub latency_ns: u64,
    pub compute_ns: u64,
    pub mode: u32,
    pub saturated: u32,
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

impl Default for ControllerTelemetry {
    fn default() -> Self {
        Self {
            seq: 0,
            publish_ns: 0,
            u_c: [0.0; 6],
            e_c: [0.0; 6],
            xi: [0.0; JOINTS],
            qd_r: [0.0; JOINTS],
            qdd_r: [0.0; JOINTS],
            u_s: [0.0; PARAMETERS],
            theta_hat: [0.0; PARAMETERS],
            jacobian_condition: 0.0,
            latency_ns: 0,
            compute_ns: 0,
            mode: 0,
            saturated: 0,
            sample: 0,
        }
    }
}

/// Plant → recorder only, every tick: what no other process can measure.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::GroundTruth::v6")]
pub struct GroundTruth {
    pub seq: u64,
    pub publish_ns: u64,
    /// The true g_co (target in the camera frame) and g_wc (camera in the world).
    pub p_co: [f64; 3],
    pub r_co: [f64; 9],
    pub p_wc: [f64; 3],
    pub r_wc: [f64; 9],
    /// This publisher's sample number, from 0 (a restarted publisher starts again): gaps are
    /// samples lost on the way. Set by `ipc::Publisher`.
    pub sample: u64,
}

/// Executive → nodes: start and stop.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::RunControl::v6")]
pub struct RunControl {
    pub seq: u64,
    pub publish_ns: u64,
    /// A [`Command`] code.
    pub command: u32,
    pub _reserved: u32,
    /// For START: the CLOCK_MONOTONIC time of tick 0.
    pub start_ns: u64,
}

/// Executive → plant in lockstep, after each cycle of the supervision loop: the newest tick
/// it has recorded. The plant runs at most [`RECORDER_SLACK`] ticks ahead of it, so that a
/// recorder the machine stalls slows a lockstep run down instead of losing samples from its
/// buffers. Not in the run log (it is the recorder's own account).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::Recorded::v6")]
pub struct Recorded {
    pub seq: u64,
    pub publish_ns: u64,
    /// The newest joint state recorded.
    pub tick: u64,
    pub sample: u64,
}

/// How far a lockstep plant may run ahead of the recording: half the recorder's buffer
/// (`ipc::RECORDER_BUFFER`), so that the samples of every topic still unread fit.
pub const RECORDER_SLACK: u64 = 1024;

/// A code on the wire that is not one of its enum's values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownCode {
    /// What the code is of ("role", "node state", ...).
    pub of: &'static str,
    pub code: u32,
}

impl std::fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "unknown {} code {}", self.of, self.code)
    }
}

impl std::error::Error for UnknownCode {}

/// A `u32` field's values as a `#[repr(u32)]` enum: `code()` to put it on the wire,
/// `TryFrom<u32>` to read it back, `name()` for reports.
macro_rules! wire_enum {
    ($(#[$m:meta])* $name:ident, $of:literal { $($(#[$vm:meta])* $v:ident = $code:literal, $text:literal;)* }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $($(#[$vm])* $v = $code,)*
        }

        impl $name {
            pub const ALL: [$name; [$($code),*].len()] = [$($name::$v),*];

            pub fn code(self) -> u32 {
                self as u32
            }

            pub fn name(self) -> &'static str {
                match self {
                    $($name::$v => $text,)*
                }
            }

            /// The variant's name as written in the code (`SingularHold`), for generated
            /// clients.
            pub fn ident(self) -> &'static str {
                match self {
                    $($name::$v => stringify!($v),)*
                }
            }
        }

        impl TryFrom<u32> for $name {
            type Error = UnknownCode;
            fn try_from(code: u32) -> Result<Self, UnknownCode> {
                match code {
                    $($code => Ok($name::$v),)*
                    _ => Err(UnknownCode { of: $of, code }),
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

wire_enum! {
    /// `RunControl.command`.
    Command, "run command" {
        Start = 1, "start";
        /// Orderly stop: controller first, plant to its safe stop, everyone flushes.
        Stop = 2, "stop";
        /// After a restarted process rejoined: the plant leaves its safe stop (if it is in
        /// one) and applies the torques that answer its ticks again.
        Resume = 3, "resume";
    }
}

wire_enum! {
    /// `NodeStatus.role`: one process of the set, in data-flow order.
    Role, "role" {
        Plant = 1, "plant";
        Observer = 2, "observer";
        Controller = 3, "controller";
    }
}

impl Role {
    /// Its slot in a process table (0, 1, 2 in data-flow order).
    pub fn index(self) -> usize {
        self as usize - 1
    }

    pub fn from_index(i: usize) -> Option<Role> {
        Self::ALL.get(i).copied()
    }

    pub fn from_name(name: &str) -> Option<Role> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }
}

wire_enum! {
    /// `NodeStatus.state`.
    NodeState, "node state" {
        /// Ports created and connected; waiting for START.
        Ready = 1, "ready";
        Running = 2, "running";
        /// Finished and flushed; about to exit.
        Done = 3, "done";
        Failed = 4, "failed";
    }
}

wire_enum! {
    /// `TorqueCommand.mode` and `ControllerTelemetry.mode`: which law made the torque.
    ControllerMode, "controller mode" {
        /// The robust visual feedback law.
        Track = 0, "track";
        /// J_b is singular or too badly conditioned: gravity compensation plus joint damping.
        SingularHold = 1, "hold (singular J_b)";
        /// An input was not finite: gravity compensation plus damping (or zero torque if even
        /// q is not finite).
        InvalidInput = 2, "hold (invalid input)";
        /// The estimate is older than the estimate deadline: the same hold.
        StaleHold = 3, "hold (stale estimate)";
        /// The observer reports vision lost or settling: the robust law holds the joint
        /// posture the arm had when the hold began. Kept up for `vision.safe_stop_after_s`,
        /// it puts the plant in its safe stop.
        VisionHold = 4, "hold (vision lost)";
        /// A joint is within `controller.joint_limit_margin_deg` of its limit and the law
        /// would drive it further: the posture is held.
        LimitHold = 5, "hold (joint limit)";
    }
}

wire_enum! {
    /// `PoseEstimate.vision`: whether the estimate rests on frames.
    VisionState, "vision state" {
        /// Frames are being accepted: the estimate is corrected by eq. (23).
        Tracking = 0, "tracking";
        /// No frame accepted for `vision.lost_after_s`: the estimate is predicted from the
        /// joint states alone (u_e = 0).
        Lost = 1, "lost";
        /// Frames are accepted again after a loss or a re-initialisation, fewer than
        /// `vision.settle_frames` in a row so far.
        Settling = 2, "settling";
    }
}

/// Nodes → executive, a few times a second: liveness and progress.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("vfx::NodeStatus::v6")]
pub struct NodeStatus {
    pub seq: u64,
    pub publish_ns: u64,
    /// A [`Role`] code.
    pub role: u32,
    /// A [`NodeState`] code.
    pub state: u32,
    /// The last tick processed.
    pub tick: u64,
    /// Deadline misses so far (the node's own paths).
    pub misses: u64,
    pub pid: u32,
    pub contract_version: u32,
}

pub mod services {
    pub const JOINT_STATE: &str = "vfx/joint_state";
    pub const CAMERA_FRAME: &str = "vfx/camera_frame";
    pub const POSE_ESTIMATE: &str = "vfx/pose_estimate";
    pub const TORQUE_COMMAND: &str = "vfx/torque_command";
    pub const CONTROLLER_TELEMETRY: &str = "vfx/controller_telemetry";
    pub const GROUND_TRUTH: &str = "vfx/ground_truth";
    pub const RUN_CONTROL: &str = "vfx/run_control";
    pub const NODE_STATUS: &str = "vfx/node_status";
    pub const RECORDED: &str = "vfx/recorded";

    /// The topics that keep their newest sample (iceoryx2 history) for a process that joins a
    /// run under way (a restart): it receives the current joint state and estimate at once,
    /// and the last run command, so that it stops if a STOP came before it.
    pub fn keeps_newest(name: &str) -> bool {
        matches!(name, JOINT_STATE | POSE_ESTIMATE | RUN_CONTROL | RECORDED)
    }
}

/// A sample that carries its publisher's sample number (`ipc::Publisher` stamps it).
pub trait Stamped {
    fn stamp(&mut self, sample: u64);
}

macro_rules! stamped {
    ($($t:ty),*) => {
        $(impl Stamped for $t {
            fn stamp(&mut self, sample: u64) {
                self.sample = sample;
            }
        })*
    };
}
stamped!(
    JointState,
    CameraFrame,
    PoseEstimate,
    TorqueCommand,
    ControllerTelemetry,
    GroundTruth,
    Recorded
);

// The control and status topics number their samples in `seq` (from 1) already.
impl Stamped for RunControl {
    fn stamp(&mut self, _: u64) {}
}
impl Stamped for NodeStatus {
    fn stamp(&mut self, _: u64) {}
}

// Conversions between the samples and the model's types: exact copies of the f64 values, so a
// lockstep run over iceoryx2 computes bit for bit what the in-process run computes.

use model::camera::{Features, Visibility};
use model::se3::RigidMotion;
use nalgebra::{Matrix3, Vector2, Vector3};

/// (p, R) from a position and a row-major rotation.
pub fn motion(position: &[f64; 3], rotation: &[f64; 9]) -> RigidMotion {
    RigidMotion::new(Vector3::from(*position), Matrix3::from_row_slice(rotation))
}

/// A rigid motion as a position and a row-major rotation.
pub fn motion_arrays(g: &RigidMotion) -> ([f64; 3], [f64; 9]) {
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = g.r[(i, j)];
        }
    }
    ([g.p.x, g.p.y, g.p.z], r)
}

fn visibility_code(v: Visibility) -> u8 {
    match v {
        Visibility::Visible => 0,
        Visibility::BehindCamera => 1,
        Visibility::OutsideImage => 2,
        Visibility::Dropped => 3,
    }
}

fn visibility(c: u8) -> Visibility {
    match c {
        0 => Visibility::Visible,
        1 => Visibility::BehindCamera,
        2 => Visibility::OutsideImage,
        // Unknown codes are not trusted.
        _ => Visibility::Dropped,
    }
}

impl CameraFrame {
    pub fn from_features(f: &Features) -> Self {
        let mut out = CameraFrame {
            n: f.n.min(MAX_FEATURES) as u32,
            ..Default::default()
        };
        for i in 0..out.n as usize {
            out.features[i] = [f.f[i].x, f.f[i].y];
            out.visibility[i] = visibility_code(f.visibility[i]);
        }
        out
    }

    pub fn to_features(&self) -> Features {
        let n = (self.n as usize).min(MAX_FEATURES);
        let mut f = Features {
            n,
            f: [Vector2::zeros(); MAX_FEATURES],
            visibility: [Visibility::Dropped; MAX_FEATURES],
        };
        for i in 0..n {
            f.f[i] = Vector2::new(self.features[i][0], self.features[i][1]);
            f.visibility[i] = visibility(self.visibility[i]);
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn wire_codes_read_back_and_unknown_codes_are_named() {
        for r in Role::ALL {
            assert_eq!(Role::try_from(r.code()), Ok(r));
            assert_eq!(Role::from_index(r.index()), Some(r));
        }
        for c in Command::ALL {
            assert_eq!(Command::try_from(c.code()), Ok(c));
        }
        for st in NodeState::ALL {
            assert_eq!(NodeState::try_from(st.code()), Ok(st));
        }
        for m in ControllerMode::ALL {
            assert_eq!(ControllerMode::try_from(m.code()), Ok(m));
        }
        // The codes external clients mirror (README contract table).
        assert_eq!(
            [
                Role::Plant.code(),
                Role::Observer.code(),
                Role::Controller.code()
            ],
            [1, 2, 3]
        );
        assert_eq!(Command::Stop.code(), 2);
        assert_eq!(NodeState::Done.code(), 3);
        assert_eq!(ControllerMode::StaleHold.code(), 3);
        assert_eq!(ControllerMode::VisionHold.code(), 4);
        assert_eq!(VisionState::Lost.code(), 1);
        let e = Role::try_from(0).unwrap_err();
        assert_eq!(e.to_string(), "unknown role code 0");
        assert!(NodeState::try_from(5).is_err());
        assert!(Command::try_from(0).is_err());
        assert!(ControllerMode::try_from(6).is_err());
    }

    /// The layouts an external client mirrors: a change here must bump CONTRACT_VERSION and
    /// the type names, and regenerate `python/src/vfx/contract.json`.
    #[test]
    fn layouts_are_fixed() {
        assert_eq!(size_of::<JointState>(), 24 + 3 * JOINTS * 8 + 8 + 8);
        assert_eq!(size_of::<CameraFrame>(), 40 + 16 + 256 + 8);
        assert_eq!(size_of::<PoseEstimate>(), 16 + 18 * 8 + 32 + 16 + 8);
        assert_eq!(size_of::<TorqueCommand>(), 16 + JOINTS * 8 + 8 + 8);
        assert_eq!(
            (size_of::<JointState>(), size_of::<TorqueCommand>()),
            (208, 88)
        );
        assert_eq!(size_of::<GroundTruth>(), 16 + 24 * 8 + 8);
        for a in [
            align_of::<JointState>(),
            align_of::<CameraFrame>(),
            align_of::<TorqueCommand>(),
        ] {
            assert_eq!(a, 8);
        }
        assert_eq!(
            unsafe { <JointState as iceoryx2::prelude::ZeroCopySend>::type_name() },
            "vfx::JointState::v6"
        );
    }
}
