//! The run log's standard channels, derived from the recorded samples by the supervision loop
//! (never on a 1 kHz path) so that a viewer that knows ROS 2's messages shows the run without
//! the project's own types: `sensor_msgs/JointState` with the joint names, the transforms as
//! `tf2_msgs/TFMessage` (`/tf` per joint state, `/tf_static` at the start of every file), and
//! the robot as URDF (`/robot_description`, `std_msgs/String`, also at the start of every
//! file). Frames: `world` (the robot's base frame too) → `base_link` → `link1` … `link6` →
//! `flange` → `camera` → `target_estimate` (the observer's estimate of the target), and
//! `world` → `target` (the true target). Free-camera scenarios (no arm) get `world` →
//! `camera` from the ground truth instead.

use crate::contract::{GroundTruth, JointState, PoseEstimate, services};
use crate::runlog::{Derived, RunLog};
use crate::scenario::Scenario;
use model::robot::{JointVector, Model, NJ};
use model::se3::RigidMotion;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A CDR (XCDR1, this machine's byte order) message under construction: the encapsulation
/// header, then every value at its natural alignment counted from after the header.
pub struct Cdr {
    buf: Vec<u8>,
}

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdr {
    pub fn new() -> Self {
        let mut buf = Vec::with_capacity(2048);
        buf.extend_from_slice(&crate::runlog::CDR_HEADER);
        Self { buf }
    }

    /// Starts the next message in the same buffer.
    pub fn clear(&mut self) {
        self.buf.truncate(4);
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    pub fn u32(&mut self, x: u32) {
        self.align(4);
        self.buf.extend_from_slice(&x.to_ne_bytes());
    }

    pub fn i32(&mut self, x: i32) {
        self.align(4);
        self.buf.extend_from_slice(&x.to_ne_bytes());
    }

    pub fn f64(&mut self, x: f64) {
        self.align(8);
        self.buf.extend_from_slice(&x.to_ne_bytes());
    }

    /// A string: its length with the terminating NUL, its bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A sequence's length (its elements follow).
    pub fn len(&mut self, n: usize) {
        self.u32(n as u32);
    }

    /// `std_msgs/Header`: the stamp (wall-clock nanoseconds) and the frame.
    pub fn header(&mut self, stamp_ns: u64, frame: &str) {
        self.i32((stamp_ns / 1_000_000_000) as i32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame);
    }

    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }
}

const HEADER_DEFS: &str =
    "================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// `sensor_msgs/msg/JointState` with its dependencies, as `ros2msg` schema text.
pub fn joint_state_schema() -> String {
    format!(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n{HEADER_DEFS}"
    )
}

/// `tf2_msgs/msg/TFMessage` with its dependencies.
pub fn tf_schema() -> String {
    format!(
        "geometry_msgs/TransformStamped[] transforms
================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
{HEADER_DEFS}================================================================================
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
"
    )
}

/// The joints' names in `/joint_states`, as the URDF names them.
pub const JOINT_NAMES: [&str; NJ] = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];

/// One transform: the child frame's pose in its parent's.
struct Tf<'a> {
    parent: &'a str,
    child: &'a str,
    pose: RigidMotion,
}

fn transforms(c: &mut Cdr, stamp_ns: u64, tfs: &[Tf<'_>]) {
    c.clear();
    c.len(tfs.len());
    for t in tfs {
        c.header(stamp_ns, t.parent);
        c.string(t.child);
        for x in t.pose.p.iter() {
            c.f64(*x);
        }
        let q = quaternion(&t.pose.r);
        for x in [q.i, q.j, q.k, q.w] {
            c.f64(x);
        }
    }
}

fn quaternion(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r))
}

fn encode_joint_state(c: &mut Cdr, stamp: u64, j: &JointState) {
    c.clear();
    c.header(stamp, "base_link");
    c.len(NJ);
    for n in JOINT_NAMES {
        c.string(n);
    }
    for v in [&j.q, &j.qd, &j.applied] {
        c.len(NJ);
        for x in v {
            c.f64(*x);
        }
    }
}

/// The link frames at joint state `j` and the estimate in the camera; false (nothing
/// encoded) for a state the kinematics refuses (a recorded state is finite, as the plant never
/// publishes a NaN: should one not be, its transforms are left out rather than invented).
fn encode_links(
    c: &mut Cdr,
    stamp: u64,
    arm: &Model,
    j: &JointState,
    estimate: Option<&PoseEstimate>,
) -> bool {
    let Ok(kin) = arm.kinematics(&JointVector::from_column_slice(&j.q)) else {
        return false;
    };
    const LINKS: [&str; NJ + 1] = [
        "base_link",
        "link1",
        "link2",
        "link3",
        "link4",
        "link5",
        "link6",
    ];
    let mut tfs: Vec<Tf<'_>> = (0..NJ)
        .map(|i| {
            let to = *kin.joint_frame(i);
            let pose = if i == 0 {
                to
            } else {
                kin.joint_frame(i - 1).inverse().compose(&to)
            };
            Tf {
                parent: LINKS[i],
                child: LINKS[i + 1],
                pose,
            }
        })
        .collect();
    tfs.extend(estimate.map(estimate_tf));
    transforms(c, stamp, &tfs);
    true
}

/// The observer's estimate of the target in the camera.
fn estimate_tf(e: &PoseEstimate) -> Tf<'static> {
    Tf {
        parent: "camera",
        child: "target_estimate",
        pose: RigidMotion::new(
            Vector3::from_column_slice(&e.p),
            Matrix3::from_row_slice(&e.r),
        ),
    }
}

/// The bytes the derived channels add to the run log per tick (their messages have fixed
/// sizes; `overhead` is what the log adds to each message).
pub fn bytes_per_tick(s: &Scenario, overhead: usize) -> f64 {
    let mut c = Cdr::new();
    match &s.arm {
        Some(arm) => {
            let j = JointState::default();
            encode_joint_state(&mut c, 0, &j);
            let n = c.bytes().len();
            let e = PoseEstimate {
                r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                ..Default::default()
            };
            encode_links(&mut c, 0, &arm.truth, &j, Some(&e));
            (n + c.bytes().len() + 2 * overhead) as f64
        }
        None => {
            let two = [
                Tf {
                    parent: "world",
                    child: "camera",
                    pose: RigidMotion::identity(),
                },
                estimate_tf(&PoseEstimate::default()),
            ];
            transforms(&mut c, 0, &two);
            (c.bytes().len() + overhead) as f64
        }
    }
}

/// The channels and what they are derived with.
pub struct ViewerChannels {
    joint_states: Option<Derived>,
    tf: Derived,
    /// The true robot, for the link frames.
    arm: Option<Model>,
    cdr: Cdr,
}

impl ViewerChannels {
    /// Adds the channels to `log` and writes the latched messages (robot description, static
    /// transforms).
    pub fn create(log: &mut RunLog, s: &Scenario) -> Result<Self, String> {
        let arm = s.arm.as_ref().map(|a| a.truth);
        let mut cdr = Cdr::new();
        let joint_states = arm
            .map(|_| {
                log.derived_channel(
                    "/joint_states",
                    "sensor_msgs/msg/JointState",
                    &joint_state_schema(),
                    services::JOINT_STATE,
                )
            })
            .transpose()?;
        let tf = log.derived_channel(
            "/tf",
            "tf2_msgs/msg/TFMessage",
            &tf_schema(),
            if arm.is_some() {
                services::JOINT_STATE
            } else {
                services::GROUND_TRUTH
            },
        )?;
        let tf_static = log.derived_channel(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            &tf_schema(),
            services::JOINT_STATE,
        )?;
        let mut statics = vec![Tf {
            parent: "world",
            child: "target",
            pose: s.target_pose,
        }];
        if let Some(m) = &arm {
            let robot = log.derived_channel(
                "/robot_description",
                "std_msgs/msg/String",
                "string data\n",
                services::JOINT_STATE,
            )?;
            cdr.clear();
            cdr.string(&m.urdf(&s.spec.name));
            log.latch(robot, cdr.bytes().to_vec());
            statics.extend([
                Tf {
                    parent: "world",
                    child: "base_link",
                    pose: RigidMotion::identity(),
                },
                Tf {
                    parent: "link6",
                    child: "flange",
                    pose: m.geometry.flange,
                },
                Tf {
                    parent: "flange",
                    child: "camera",
                    pose: m.geometry.mount,
                },
            ]);
        }
        let now = log.wall(crate::clock::now_ns());
        transforms(&mut cdr, now, &statics);
        log.latch(tf_static, cdr.bytes().to_vec());
        Ok(Self {
            joint_states,
            tf,
            arm,
            cdr,
        })
    }

    /// `/joint_states` and `/tf` of joint state `j`, received at `recv_ns`, with the newest
    /// estimate.
    pub fn joint_state(
        &mut self,
        log: &mut RunLog,
        j: &JointState,
        recv_ns: u64,
        estimate: Option<&PoseEstimate>,
    ) {
        let (Some(arm), Some(ch)) = (&self.arm, self.joint_states) else {
            return;
        };
        let stamp = log.wall(j.publish_ns);
        encode_joint_state(&mut self.cdr, stamp, j);
        log.write_derived(ch, j.seq, recv_ns, j.publish_ns, self.cdr.bytes());
        if encode_links(&mut self.cdr, stamp, arm, j, estimate) {
            log.write_derived(self.tf, j.seq, recv_ns, j.publish_ns, self.cdr.bytes());
        }
    }

    /// Free-camera scenarios: `/tf` of the camera in the world from the ground truth, and the
    /// newest estimate in the camera.
    pub fn ground_truth(
        &mut self,
        log: &mut RunLog,
        g: &GroundTruth,
        recv_ns: u64,
        estimate: Option<&PoseEstimate>,
    ) {
        if self.arm.is_some() {
            return;
        }
        let stamp = log.wall(g.publish_ns);
        let pose = RigidMotion::new(
            Vector3::from_column_slice(&g.p_wc),
            Matrix3::from_row_slice(&g.r_wc),
        );
        let mut tfs = vec![Tf {
            parent: "world",
            child: "camera",
            pose,
        }];
        tfs.extend(estimate.map(estimate_tf));
        transforms(&mut self.cdr, stamp, &tfs);
        log.write_derived(self.tf, g.seq, recv_ns, g.publish_ns, self.cdr.bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_from_after_the_header() {
        let mut c = Cdr::new();
        c.string("ab"); // 4 + 3 bytes
        c.f64(1.0); // padded to 8
        assert_eq!(c.bytes().len(), 4 + 4 + 3 + 1 + 8);
        assert_eq!(&c.bytes()[4..8], &3u32.to_ne_bytes());
        assert_eq!(&c.bytes()[8..11], b"ab\0");
        assert_eq!(&c.bytes()[12..20], &1.0f64.to_ne_bytes());
        c.clear();
        c.header(3_000_000_007, "w");
        assert_eq!(&c.bytes()[4..8], &3i32.to_ne_bytes());
        assert_eq!(&c.bytes()[8..12], &7u32.to_ne_bytes());
    }

    #[test]
    fn a_quaternion_turns_as_its_matrix() {
        let r = model::se3::rot_z(0.7) * model::se3::rot_x(-1.2);
        let q = quaternion(&r);
        let v = Vector3::new(0.3, -0.5, 0.8);
        assert!((q * v - r * v).norm() < 1e-12);
    }
}
