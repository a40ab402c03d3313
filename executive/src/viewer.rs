//! The run log's standard channels, derived from the recorded samples by the supervision loop
//! (never on a 1 kHz path) so that a viewer that knows ROS 2's messages shows the run without
//! the project's own types: `sensor_msgs/JointState` with the joint names, the transforms as
//! `tf2_msgs/TFMessage` (`/tf` per joint state, `/tf_static` at the start of every file), and
//! the robot as URDF (`/robot_description`, `std_msgs/String`, also at the start of every
//! file). Frames: `world` (the robot's base frame too) → `base_link` → `link1` … `link6` →
//! `flange` → `camera` → `target_estimate` (the observer's estimate of the target), and
//! `world` → `target` (the true target). Free-camera scenarios (no arm) get `world` →
//! `camera` from the ground truth instead. The camera, per frame: `foxglove_msgs/CameraCalibration`
//! (`/camera/calibration`), a black image of the camera's size (`/camera/image`,
//! `sensor_msgs/CompressedImage`, PNG) and `foxglove_msgs/ImageAnnotations`
//! (`/camera/annotations`: the measured features, and the target projected through the newest
//! estimate) to draw on it, all stamped with the capture time.

use crate::runlog::{Derived, RunLog, RunLogError};
use crate::supervisor::live::{LiveChannel, LiveServer};
use crate::supervisor::metrics::ListenError;
use model::robot::{JointVector, Model, PARAM_GROUPS, Theta, distances, link_names};
use model::se3::RigidMotion;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use runtime::contract::{
    CameraFrame, ControllerTelemetry, GroundTruth, JointState, PoseEstimate, services,
};
use runtime::scenario::Scenario;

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
    pub fn u8(&mut self, x: u8) {
        self.buf.push(x);
    }

    /// `builtin_interfaces/Time` of wall-clock nanoseconds.
    pub fn time(&mut self, ns: u64) {
        self.i32((ns / 1_000_000_000) as i32);
        self.u32((ns % 1_000_000_000) as u32);
    }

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

    pub fn u64(&mut self, x: u64) {
        self.align(8);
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
        self.time(stamp_ns);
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

/// `vfx_msgs/msg/ThetaDistance`: the tick and ‖θ̂ − θ‖ of each parameter group, in
/// [`PARAM_GROUPS`]' order.
pub fn theta_distance_schema() -> String {
    let mut t = String::from("std_msgs/Header header\nuint64 seq\n");
    for g in PARAM_GROUPS {
        t += &format!("float64 {g}\n");
    }
    t + HEADER_DEFS
}

/// A `vfx_msgs/msg/ThetaDistance` of tick `seq`.
fn encode_theta_distance(c: &mut Cdr, stamp: u64, seq: u64, d: &[f64; PARAM_GROUPS.len()]) {
    c.clear();
    c.header(stamp, "");
    c.u64(seq);
    for x in d {
        c.f64(*x);
    }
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

const TIME_DEF: &str =
    "================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// `sensor_msgs/msg/CompressedImage` with its dependencies.
pub fn image_schema() -> String {
    format!("std_msgs/Header header\nstring format\nuint8[] data\n{HEADER_DEFS}")
}

/// `foxglove_msgs/msg/CameraCalibration`.
pub fn calibration_schema() -> String {
    format!(
        "builtin_interfaces/Time timestamp\nstring frame_id\nuint32 width\nuint32 height\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n{TIME_DEF}"
    )
}

/// `foxglove_msgs/msg/ImageAnnotations` with its dependencies.
pub fn annotations_schema() -> String {
    format!(
        "foxglove_msgs/CircleAnnotation[] circles
foxglove_msgs/PointsAnnotation[] points
foxglove_msgs/TextAnnotation[] texts
================================================================================
MSG: foxglove_msgs/CircleAnnotation
builtin_interfaces/Time timestamp
foxglove_msgs/Point2 position
float64 diameter
float64 thickness
foxglove_msgs/Color fill_color
foxglove_msgs/Color outline_color
================================================================================
MSG: foxglove_msgs/PointsAnnotation
builtin_interfaces/Time timestamp
uint8 UNKNOWN=0
uint8 POINTS=1
uint8 LINE_LOOP=2
uint8 LINE_STRIP=3
uint8 LINE_LIST=4
uint8 type
foxglove_msgs/Point2[] points
foxglove_msgs/Color outline_color
foxglove_msgs/Color[] outline_colors
foxglove_msgs/Color fill_color
float64 thickness
================================================================================
MSG: foxglove_msgs/TextAnnotation
builtin_interfaces/Time timestamp
foxglove_msgs/Point2 position
string text
float64 font_size
foxglove_msgs/Color text_color
foxglove_msgs/Color background_color
================================================================================
MSG: foxglove_msgs/Point2
float64 x
float64 y
================================================================================
MSG: foxglove_msgs/Color
float64 r
float64 g
float64 b
float64 a
{TIME_DEF}"
    )
}

/// Measured features (green) and the estimate's projection (red).
const MEASURED: [f64; 4] = [0.1, 0.9, 0.2, 1.0];
const PROJECTED: [f64; 4] = [1.0, 0.2, 0.2, 1.0];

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

/// `sensor_msgs/JointState` of the arm's joints (the sample's first `names.len()` entries).
fn encode_joint_state(c: &mut Cdr, stamp: u64, joint_state: &JointState, names: &[String]) {
    c.clear();
    c.header(stamp, "base_link");
    let n = names.len();
    c.len(n);
    for name in names {
        c.string(name);
    }
    for v in [&joint_state.q, &joint_state.qd, &joint_state.applied] {
        c.len(n);
        for x in &v[..n] {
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
    links: &[String],
    joint_state: &JointState,
    estimate: Option<&PoseEstimate>,
) -> bool {
    let Ok(kin) = arm.kinematics(&JointVector::from_column_slice(&joint_state.q)) else {
        return false;
    };
    let mut tfs: Vec<Tf<'_>> = (0..arm.dof())
        .map(|i| {
            let to = *kin.joint_frame(i);
            let pose = if i == 0 {
                to
            } else {
                kin.joint_frame(i - 1).inverse().compose(&to)
            };
            Tf {
                parent: &links[i],
                child: &links[i + 1],
                pose,
            }
        })
        .collect();
    tfs.extend(estimate.map(estimate_tf));
    transforms(c, stamp, &tfs);
    true
}

/// The pinhole camera without distortion, as `CameraCalibration` in the `camera` frame.
fn encode_calibration(c: &mut Cdr, stamp: u64, i: &model::camera::Intrinsics) {
    c.clear();
    c.time(stamp);
    c.string("camera");
    c.u32(i.width().round() as u32);
    c.u32(i.height().round() as u32);
    c.string("plumb_bob");
    c.len(5);
    for _ in 0..5 {
        c.f64(0.0);
    }
    let (fx, fy, cx, cy) = (i.fx(), i.fy(), i.cx(), i.cy());
    let k = [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0];
    let r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    for x in k.iter().chain(&r).chain(&p) {
        c.f64(*x);
    }
}

fn camera_png(i: &model::camera::Intrinsics) -> Vec<u8> {
    crate::png::black(i.width().round() as u32, i.height().round() as u32)
}

fn encode_image(c: &mut Cdr, stamp: u64, png: &[u8]) {
    c.clear();
    c.header(stamp, "camera");
    c.string("png");
    c.len(png.len());
    c.buf.extend_from_slice(png);
}

fn color(c: &mut Cdr, rgba: [f64; 4]) {
    for x in rgba {
        c.f64(x);
    }
}

/// Two point sets (measured, projected) and a label, as `ImageAnnotations`.
fn encode_annotations(
    c: &mut Cdr,
    stamp: u64,
    measured: &[[f64; 2]],
    projected: &[[f64; 2]],
    frame: u64,
) {
    c.clear();
    c.len(0); // circles
    c.len(2);
    for (pts, rgba, size) in [(measured, MEASURED, 6.0), (projected, PROJECTED, 4.0)] {
        c.time(stamp);
        c.u8(1); // POINTS
        c.len(pts.len());
        for p in pts {
            c.f64(p[0]);
            c.f64(p[1]);
        }
        color(c, rgba);
        c.len(0); // outline_colors
        color(c, rgba);
        c.f64(size);
    }
    c.len(1);
    c.time(stamp);
    c.f64(8.0);
    c.f64(20.0);
    c.string(&format!("frame {frame}: measured (green), estimate (red)"));
    c.f64(14.0);
    color(c, [1.0, 1.0, 1.0, 1.0]);
    color(c, [0.0, 0.0, 0.0, 0.6]);
}

/// `/tf_static`: the true target in the world; with an arm, its base (the world frame), the
/// flange on the last link and the camera on the flange.
fn static_transforms<'a>(
    scenario: &Scenario,
    arm: Option<&Model>,
    links: &'a [String],
) -> Vec<Tf<'a>> {
    let mut t = vec![Tf {
        parent: "world",
        child: "target",
        pose: scenario.target_pose,
    }];
    if let Some(m) = arm {
        t.extend([
            Tf {
                parent: "world",
                child: "base_link",
                pose: RigidMotion::identity(),
            },
            Tf {
                parent: &links[m.dof()],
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
    t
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
pub fn bytes_per_tick(scenario: &Scenario, overhead: usize) -> f64 {
    let mut c = Cdr::new();
    // Per camera frame: the calibration (fixed), the annotations with every point twice.
    encode_calibration(&mut c, 0, &scenario.intrinsics);
    let calibration = c.bytes().len();
    encode_image(&mut c, 0, &camera_png(&scenario.intrinsics));
    let image = c.bytes().len();
    let n = scenario.target.len();
    encode_annotations(&mut c, 0, &vec![[0.0; 2]; n], &vec![[0.0; 2]; n], 100_000);
    let per_frame = calibration + image + c.bytes().len() + 3 * overhead;
    let frames = scenario.spec.camera.rate_hz * scenario.period_s * per_frame as f64;
    frames
        + match &scenario.arm {
            Some(arm) => {
                let j = JointState::default();
                encode_joint_state(&mut c, 0, &j, &arm.joint_names);
                let n = c.bytes().len();
                let e = PoseEstimate {
                    r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    ..Default::default()
                };
                let links = link_names(arm.truth.dof());
                encode_links(&mut c, 0, &arm.truth, &links, &j, Some(&e));
                let tf = c.bytes().len();
                encode_theta_distance(&mut c, 0, 0, &[0.0; PARAM_GROUPS.len()]);
                (n + tf + c.bytes().len() + 3 * overhead) as f64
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

/// The rate the live view gets the per-tick channels at (`/joint_states`, `/tf`); the camera's
/// come at the camera's rate.
pub const LIVE_RATE_HZ: f64 = 50.0;

/// A derived channel: where it goes in the log, and its id in the live view.
#[derive(Clone, Copy)]
struct Ch {
    log: Derived,
    live: u32,
}

/// Makes the channels in the log and lists them for the live view.
struct Builder<'a> {
    log: &'a mut RunLog,
    live: Vec<LiveChannel>,
}

impl Builder<'_> {
    fn add(
        &mut self,
        topic: &str,
        schema_name: &'static str,
        schema: &str,
        from: &'static str,
        rate_hz: f64,
    ) -> Result<Ch, RunLogError> {
        let log = self.log.derived_channel(topic, schema_name, schema, from)?;
        self.live.push(LiveChannel {
            topic: topic.to_string(),
            schema_name: schema_name.to_string(),
            schema: schema.to_string(),
            latched: rate_hz == 0.0,
            rate_hz,
        });
        Ok(Ch {
            log,
            live: self.live.len() as u32 - 1,
        })
    }
}

impl Builder<'_> {
    /// `/robot_description` (arms) and `/tf_static`, written now and at the start of every
    /// later file; for the live view, (channel, stamp, payload) of each.
    fn latched(
        &mut self,
        cdr: &mut Cdr,
        scenario: &Scenario,
        tf_static: Ch,
        joint_names: &[String],
        links: &[String],
    ) -> Result<Vec<(u32, u64, Vec<u8>)>, RunLogError> {
        let arm = scenario.arm.as_ref().map(|a| a.truth);
        let mut latched = vec![];
        if let Some(m) = &arm {
            let robot = self.add(
                "/robot_description",
                "std_msgs/msg/String",
                "string data\n",
                services::JOINT_STATE,
                0.0,
            )?;
            cdr.clear();
            cdr.string(&m.urdf(&scenario.spec.name, joint_names));
            self.log.latch(robot.log, cdr.bytes().to_vec());
            let now = self.log.wall(runtime::clock::now_ns());
            latched.push((robot.live, now, cdr.bytes().to_vec()));
        }
        let now = self.log.wall(runtime::clock::now_ns());
        transforms(cdr, now, &static_transforms(scenario, arm.as_ref(), links));
        self.log.latch(tf_static.log, cdr.bytes().to_vec());
        latched.push((tf_static.live, now, cdr.bytes().to_vec()));
        Ok(latched)
    }

    /// `/controller/theta_distance`, one per telemetry sample.
    fn theta_distance(&mut self, rate_hz: f64) -> Result<Ch, RunLogError> {
        self.add(
            "/controller/theta_distance",
            "vfx_msgs/msg/ThetaDistance",
            &theta_distance_schema(),
            services::CONTROLLER_TELEMETRY,
            rate_hz,
        )
    }
}

/// The channels and what they are derived with.
pub struct ViewerChannels {
    joint_states: Option<Ch>,
    /// `/controller/theta_distance` and the true θ it measures θ̂ against (arms only).
    theta_distance: Option<(Ch, Theta)>,
    tf: Ch,
    calibration: Ch,
    image: Ch,
    annotations: Ch,
    /// The black PNG of the camera's size.
    png: Vec<u8>,
    intrinsics: model::camera::Intrinsics,
    target: model::camera::Target,
    /// The true robot, for the link frames; its joints' and links' names.
    arm: Option<Model>,
    joint_names: Vec<String>,
    links: Vec<String>,
    cdr: Cdr,
    /// The live view, once attached; its channels; the latched messages to give it.
    live: Option<LiveServer>,
    live_channels: Vec<LiveChannel>,
    /// (live channel, wall-clock stamp, payload).
    latched: Vec<(u32, u64, Vec<u8>)>,
    /// Every how many ticks the per-tick channels go to the live view.
    live_every: u64,
}

impl ViewerChannels {
    /// Adds the channels to `log` and writes the latched messages (robot description, static
    /// transforms).
    pub fn create(log: &mut RunLog, scenario: &Scenario) -> Result<Self, RunLogError> {
        let arm = scenario.arm.as_ref().map(|a| a.truth);
        let joint_names = scenario
            .arm
            .as_ref()
            .map_or(vec![], |a| a.joint_names.clone());
        let links = link_names(scenario.arm.as_ref().map_or(0, |a| a.truth.dof()));
        let live_every = ((1.0 / (LIVE_RATE_HZ * scenario.period_s)).round() as u64).max(1);
        let per_tick = 1.0 / (scenario.period_s * live_every as f64);
        let camera = scenario.spec.camera.rate_hz;
        let mut b = Builder { log, live: vec![] };
        let mut cdr = Cdr::new();
        let joint_states = arm
            .map(|_| {
                b.add(
                    "/joint_states",
                    "sensor_msgs/msg/JointState",
                    &joint_state_schema(),
                    services::JOINT_STATE,
                    per_tick,
                )
            })
            .transpose()?;
        let theta_distance = match &scenario.arm {
            Some(a) => Some((b.theta_distance(per_tick)?, a.truth.dynamics.theta())),
            None => None,
        };
        let tf_from = if arm.is_some() {
            services::JOINT_STATE
        } else {
            services::GROUND_TRUTH
        };
        let tf = b.add(
            "/tf",
            "tf2_msgs/msg/TFMessage",
            &tf_schema(),
            tf_from,
            per_tick,
        )?;
        let tf_static = b.add(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            &tf_schema(),
            services::JOINT_STATE,
            0.0,
        )?;
        let [calibration, image, annotations] = [
            (
                "/camera/calibration",
                "foxglove_msgs/msg/CameraCalibration",
                calibration_schema(),
            ),
            (
                "/camera/image",
                "sensor_msgs/msg/CompressedImage",
                image_schema(),
            ),
            (
                "/camera/annotations",
                "foxglove_msgs/msg/ImageAnnotations",
                annotations_schema(),
            ),
        ]
        .map(|(topic, name, schema)| b.add(topic, name, &schema, services::CAMERA_FRAME, camera));
        let (calibration, image, annotations) = (calibration?, image?, annotations?);
        let latched = b.latched(&mut cdr, scenario, tf_static, &joint_names, &links)?;
        Ok(Self {
            joint_states,
            theta_distance,
            tf,
            calibration,
            image,
            annotations,
            png: camera_png(&scenario.intrinsics),
            intrinsics: scenario.intrinsics,
            target: scenario.target,
            arm,
            joint_names,
            links,
            cdr,
            live: None,
            live_channels: b.live,
            latched,
            live_every,
        })
    }

    /// Serves the channels live on `server` from now on (`--live`).
    pub fn attach_live(
        &mut self,
        mut server: LiveServer,
        scenario: &Scenario,
    ) -> Result<(), ListenError> {
        let meta = vec![
            ("scenario".to_string(), scenario.spec.name.clone()),
            ("live_rate_hz".to_string(), LIVE_RATE_HZ.to_string()),
        ];
        server.start(
            format!("vfx executive: {}", scenario.spec.name),
            self.live_channels.clone(),
            meta,
        )?;
        for (channel, stamp, payload) in &self.latched {
            server.offer(*channel, *stamp, payload);
        }
        self.live = Some(server);
        Ok(())
    }

    /// Messages the live view dropped (its queue was full).
    pub fn live_dropped(&self) -> u64 {
        self.live.as_ref().map_or(0, LiveServer::dropped)
    }

    /// Writes the message in the encoder to channel `channel` of the log, and offers it to the live
    /// view if `live`.
    fn emit(
        &self,
        log: &mut RunLog,
        channel: Ch,
        seq: u64,
        recv_ns: u64,
        publish_ns: u64,
        live: bool,
    ) {
        log.write_derived(channel.log, seq, recv_ns, publish_ns, self.cdr.bytes());
        if live && let Some(l) = &self.live {
            l.offer(channel.live, log.wall(publish_ns), self.cdr.bytes());
        }
    }

    /// `/joint_states` and `/tf` of joint state `j`, received at `recv_ns`, with the newest
    /// estimate.
    pub fn joint_state(
        &mut self,
        log: &mut RunLog,
        joint_state: &JointState,
        recv_ns: u64,
        estimate: Option<&PoseEstimate>,
    ) {
        let (Some(arm), Some(channel)) = (&self.arm, self.joint_states) else {
            return;
        };
        let stamp = log.wall(joint_state.publish_ns);
        let live = joint_state.seq.is_multiple_of(self.live_every);
        encode_joint_state(&mut self.cdr, stamp, joint_state, &self.joint_names);
        self.emit(
            log,
            channel,
            joint_state.seq,
            recv_ns,
            joint_state.publish_ns,
            live,
        );
        let arm = *arm;
        if encode_links(
            &mut self.cdr,
            stamp,
            &arm,
            &self.links,
            joint_state,
            estimate,
        ) {
            self.emit(
                log,
                self.tf,
                joint_state.seq,
                recv_ns,
                joint_state.publish_ns,
                live,
            );
        }
    }

    /// `/camera/calibration` and `/camera/annotations` of camera frame `f`, stamped with its
    /// capture time: the measured features, the target projected through the newest estimate.
    pub fn camera_frame(
        &mut self,
        log: &mut RunLog,
        f: &CameraFrame,
        recv_ns: u64,
        estimate: Option<&PoseEstimate>,
    ) {
        let stamp = log.wall(f.capture_ns);
        let i = self.intrinsics;
        encode_calibration(&mut self.cdr, stamp, &i);
        self.emit(log, self.calibration, f.seq, recv_ns, f.publish_ns, true);
        encode_image(&mut self.cdr, stamp, &self.png);
        self.emit(log, self.image, f.seq, recv_ns, f.publish_ns, true);
        let measured = f.to_features();
        let seen: Vec<[f64; 2]> = (0..measured.n)
            .filter(|&k| measured.visibility[k] == model::camera::Visibility::Visible)
            .map(|k| [measured.f[k].x, measured.f[k].y])
            .collect();
        let projected: Vec<[f64; 2]> = estimate
            .map(|e| {
                let g = RigidMotion::new(
                    Vector3::from_column_slice(&e.p),
                    Matrix3::from_row_slice(&e.r),
                );
                let p = model::camera::project(&i, &g, &self.target);
                (0..p.n)
                    .filter(|&k| p.visibility[k] != model::camera::Visibility::BehindCamera)
                    .map(|k| [p.f[k].x, p.f[k].y])
                    .collect()
            })
            .unwrap_or_default();
        encode_annotations(&mut self.cdr, stamp, &seen, &projected, f.seq);
        self.emit(log, self.annotations, f.seq, recv_ns, f.publish_ns, true);
    }

    /// `/controller/theta_distance` of telemetry `t`: ‖θ̂ − θ‖ per parameter group against the
    /// scenario's true robot (for the record; the controller never sees θ).
    pub fn telemetry(&mut self, log: &mut RunLog, t: &ControllerTelemetry, recv_ns: u64) {
        let Some((channel, truth)) = &self.theta_distance else {
            return;
        };
        let channel = *channel;
        let d = distances(&t.theta_hat, truth);
        encode_theta_distance(&mut self.cdr, log.wall(t.publish_ns), t.seq, &d);
        let live = t.seq.is_multiple_of(self.live_every);
        self.emit(log, channel, t.seq, recv_ns, t.publish_ns, live);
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
        let live = g.seq.is_multiple_of(self.live_every);
        self.emit(log, self.tf, g.seq, recv_ns, g.publish_ns, live);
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
