//! Scenario files (TOML): one file describes a run. Unknown keys are errors, every value is
//! checked, and a bad file gets one message that names the key. A [`Scenario`] only exists
//! validated.

use crate::faults::FaultSpec;
use model::camera::{self, Intrinsics, Target};
use model::robot::{
    DEFAULT_JACOBIAN_CONDITION_LIMIT, JointVector, Model, NJ, Perturbation, Theta, jacobian_inverse,
};
use model::se3::{RigidMotion, rot_x, rot_y, rot_z};
use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The camera's frame period in plant ticks of `period_s` (fractional: captures are at the
/// first tick at or after each multiple of it). With `period_s = 1` it is the period in seconds.
pub fn ticks_per_frame(rate_hz: f64, period_s: f64) -> f64 {
    1.0 / (rate_hz * period_s)
}

pub(crate) mod error;
#[cfg(feature = "reference")]
pub mod reference;
pub mod stability;
pub use error::ScenarioError;
pub(crate) use error::{MAX_LINE_ECHO, bounded, err, non_negative, positive};

// ---------------------------------------------------------------------------------------------
// The file as written.

/// A pose: translation (m) and roll–pitch–yaw (degrees), `R = Rz(yaw) Ry(pitch) Rx(roll)`.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation x, y, z (m).
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw (degrees), R = Rz(yaw) Ry(pitch) Rx(roll).
    #[serde(default)]
    pub rpy_deg: [f64; 3],
}

impl PoseSpec {
    pub fn to_motion(&self) -> RigidMotion {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        RigidMotion::new(
            Vector3::from(self.position_m),
            rot_z(y) * rot_y(p) * rot_x(r),
        )
    }
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// The Puma 560 with its dynamics and the eye-in-hand camera (section 4).
    Puma560,
    /// Any serial arm of up to 7 revolute joints from its URDF (`[plant.urdf]`), with the
    /// eye-in-hand camera on its tip link.
    Urdf,
    /// The camera's body velocity u_c applied directly (section 3, eqs. 9–13).
    FreeCamera,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruthSpec {
    /// One factor per link (joint): the true link's whole inertia — mass, first moment and
    /// rotational inertia, so its centre of mass stays where it is — is the nominal one times
    /// this; armature and friction are not scaled. Absent, every link as nominal.
    #[serde(default)]
    pub mass_scale: Option<Vec<f64>>,
    /// A point mass (kg) at the camera's origin (flange ∘ mount), added to the last link of
    /// the true robot; the controller's nominal model does not have it. At least 0.
    #[serde(default)]
    pub payload_kg: f64,
    /// The true link 3 gets the physical Iyy = 0.0785 kg m² in place of the published 0.086,
    /// which violates the triangle inequality. The Puma's only.
    #[serde(default)]
    pub physical_link3: bool,
}

/// `[plant.urdf]`: which file, and the chain in it.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UrdfSpec {
    /// The URDF file; a relative path is relative to the scenario file's folder (and is
    /// made absolute when the scenario is loaded, so that a run folder's copy finds it).
    pub path: PathBuf,
    /// The chain's first link, fixed to the world (gravity is −z of the URDF's root).
    pub base_link: String,
    /// The chain's last link: the flange `[plant.mount]` places the camera on.
    pub tip_link: String,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Which plant: `puma560`, `urdf` or `free-camera`.
    pub kind: PlantKind,
    /// The torque loop's period (µs): every process ticks at this rate.
    #[serde(default = "default_period_us")]
    pub period_us: u32,
    /// RK4 steps per period in the plant's integration: 1 to 100, or `"auto"` (an arm: as
    /// many as its fastest damping mode needs with a margin of two, see `executive check`).
    #[serde(default)]
    pub substeps: Substeps,
    /// An arm's initial joint angles (degrees), one per joint.
    #[serde(default)]
    pub initial_q_deg: Option<Vec<f64>>,
    /// `kind = "urdf"`: the robot.
    #[serde(default)]
    pub urdf: Option<UrdfSpec>,
    /// Free camera: initial camera pose in the world.
    #[serde(default)]
    pub initial_camera: Option<PoseSpec>,
    /// The camera frame on the flange, g_fc.
    #[serde(default = "identity_pose")]
    pub mount: PoseSpec,
    /// The true robot has Coulomb friction (|G|Tc±; the controller's θ has none).
    #[serde(default)]
    pub coulomb_friction: bool,
    /// Torque limits (N m), one per joint: commands are clipped to them. Absent, the Puma's peak torques, or a URDF's effort limits.
    #[serde(default)]
    pub torque_limit_nm: Option<Vec<f64>>,
    /// `[plant.truth]`: how the true robot differs from the controller's nominal model.
    #[serde(default = "default_truth")]
    pub truth: TruthSpec,
}

fn default_period_us() -> u32 {
    1000
}
/// `plant.substeps`: a count, or `"auto"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Substeps {
    Count(u32),
    /// As many as the arm's fastest damping mode needs: λ·h/substeps at most half of RK4's
    /// bound ([`stability::AUTO_STEP`]); 1 for the free camera.
    Auto,
}

impl Default for Substeps {
    fn default() -> Self {
        Self::Count(1)
    }
}

impl Serialize for Substeps {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Count(n) => s.serialize_u32(*n),
            Self::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for Substeps {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Substeps;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a whole number of RK4 steps (1 to 100) or \"auto\"")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Substeps, E> {
                u32::try_from(v)
                    .map(Substeps::Count)
                    .map_err(|_| E::custom(format!("{v} RK4 steps: at most 100")))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Substeps, E> {
                u64::try_from(v)
                    .map_err(|_| E::custom(format!("{v} RK4 steps: at least 1")))
                    .and_then(|v| self.visit_u64(v))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Substeps, E> {
                if v == "auto" {
                    Ok(Substeps::Auto)
                } else {
                    Err(E::custom(format!(
                        "`{}`: a whole number of RK4 steps (1 to 100) or \"auto\"",
                        v.chars().take(40).collect::<String>()
                    )))
                }
            }
        }
        d.deserialize_any(Visitor)
    }
}

#[cfg(feature = "reference")]
impl schemars::JsonSchema for Substeps {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Substeps".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "oneOf": [
                { "type": "integer", "minimum": 1, "maximum": 100 },
                { "const": "auto" }
            ]
        })
    }
}

fn identity_pose() -> PoseSpec {
    PoseSpec {
        position_m: [0.0; 3],
        rpy_deg: [0.0; 3],
    }
}
fn default_truth() -> TruthSpec {
    TruthSpec {
        mass_scale: None,
        payload_kg: 0.0,
        physical_link3: false,
    }
}
/// Peak joint torques of the Puma 560 (Corke's toolbox, `tlimit` after the gearbox), rounded.
const PUMA_TORQUE_LIMIT: [f64; 6] = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3];

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Focal length in pixels along the image's u axis.
    pub fx: f64,
    /// Focal length in pixels along v.
    pub fy: f64,
    /// Principal point u (pixels).
    pub cx: f64,
    /// Principal point v (pixels).
    pub cy: f64,
    /// Image width (pixels): a point outside [0, width) is not seen.
    pub width: f64,
    /// Image height (pixels).
    pub height: f64,
    /// Frames per second, in (0, 1/period]: a frame is captured on the plant tick nearest
    /// each multiple of 1/rate_hz.
    pub rate_hz: f64,
    /// Capture to publication (s), rounded to whole ticks; at least 0.
    #[serde(default)]
    pub latency_s: f64,
    /// Standard deviation of the Gaussian noise on each feature coordinate (pixels).
    #[serde(default)]
    pub noise_px: f64,
    /// Feature coordinates rounded to multiples of this (pixels); 0 keeps them exact.
    #[serde(default)]
    pub quantisation_px: f64,
    /// Probability that a whole frame is lost.
    #[serde(default)]
    pub frame_dropout: f64,
    /// Probability that one point of a frame is lost.
    #[serde(default)]
    pub point_dropout: f64,
    /// Seed of the camera's noise and dropouts: the same seed, the same frames.
    #[serde(default)]
    pub seed: u64,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// The object frame Σo in the world, g_wo.
    pub pose: PoseSpec,
    /// Feature points in Σo (m), 4 to 16.
    pub points_m: Vec<[f64; 3]>,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityInput {
    /// J_b(q) q̇ from the joint state.
    Measured,
    /// The controller's u_c, as in the paper.
    Commanded,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "from", rename_all = "kebab-case")]
pub enum InitialEstimate {
    /// The true initial relative pose g_co, perturbed by a translation (m) and a rotation
    /// vector (degrees) applied on the right.
    Truth {
        /// The translation added to the true position (m).
        #[serde(default)]
        position_error_m: [f64; 3],
        /// The rotation vector (degrees) applied on the right of the true rotation.
        #[serde(default)]
        rotation_error_deg: [f64; 3],
    },
    /// An explicit relative pose.
    Pose {
        /// The target's position in the camera frame (m).
        position_m: [f64; 3],
        /// Roll, pitch, yaw (degrees), R = Rz(yaw) Ry(pitch) Rx(roll).
        #[serde(default)]
        rpy_deg: [f64; 3],
    },
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObserverSpec {
    /// The camera velocity eq. (17) is driven by: `measured` (J_b q̇ from the joint state) or
    /// `commanded` (the controller's u_c, as in the paper).
    pub velocity_input: VelocityInput,
    /// Diagonal of the estimation gain K_e (1/s): translation x, y, z, rotation x, y, z.
    pub k_e: [f64; 6],
    /// `[observer.initial_estimate]`: `from = "truth"` (the true initial pose, perturbed by
    /// `position_error_m` and `rotation_error_deg`) or `from = "pose"` (`position_m`, `rpy_deg`).
    pub initial_estimate: InitialEstimate,
    /// A frame whose image Jacobian's condition number exceeds this is rejected.
    #[serde(default = "default_image_condition")]
    pub condition_limit: f64,
    /// Compensate the frame latency: compare the features with the estimate at capture time
    /// and subtract the correction applied since.
    #[serde(default = "yes")]
    pub latency_compensation: bool,
    /// Frames whose residual RMS after eq. (23) exceeds this (pixels) are rejected as outliers:
    /// the residual of the linearised fit, or of the frame against the pose the fit gives.
    #[serde(default = "default_max_residual")]
    pub max_residual_px: f64,
}

fn default_max_residual() -> f64 {
    10.0
}

fn default_image_condition() -> f64 {
    camera::DEFAULT_CONDITION_LIMIT
}
fn yes() -> bool {
    true
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "mode", rename_all = "kebab-case")]
pub enum RhoSpec {
    /// ρ_i = factor · |θ0_i − θ_i|: the bound known exactly (factor 1) or with a margin.
    Exact {
        /// The margin: 1 is the bound met with equality; at least 1 keeps eq. (35).
        factor: f64,
    },
    /// ρ_i from the uncertainty box an engineer would state: every link mass within
    /// ±`mass_scale` of nominal and a payload of up to `payload_kg` at the camera (plus link
    /// 3's inertia correction when the truth uses it).
    Box {
        /// The relative width of every nominal inertial parameter (0.2: ±20 %).
        mass_scale: f64,
        /// The largest payload (kg) at the camera the bound allows for.
        payload_kg: f64,
    },
}

/// Γ of the parameter update, one gain per parameter group of every joint's 12 (see
/// `Theta`): θ̂ moves by Γ (Yᵀξ) per second, Yᵀξ in W per unit of the parameter; 0 keeps
/// the group at its nominal value.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GammaSpec {
    /// The link masses m.
    pub mass: f64,
    /// m c_x, m c_y, m c_z.
    pub first_moment: f64,
    /// The six inertia components about the joint frame's origin.
    pub inertia: f64,
    /// The reflected motor inertias G²Jm.
    #[serde(default)]
    pub armature: f64,
    /// The viscous friction coefficients G²B.
    #[serde(default)]
    pub viscous: f64,
}

impl GammaSpec {
    /// Γ's diagonal in θ's layout.
    pub fn diagonal(&self) -> Theta {
        // In the order of `model::robot::PARAM_GROUPS`.
        let g = [
            self.mass,
            self.first_moment,
            self.inertia,
            self.armature,
            self.viscous,
        ];
        Theta::from_fn(|i, _| g[model::robot::param_group(i)])
    }
}

/// `[controller.adaptation]`: the Slotine–Li update θ̂̇ = −Γ Yᵀξ of the parameters the torque
/// law uses in place of θ0, kept inside θ0 ± `bounds` by projection. Puma only.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdaptationSpec {
    /// false: the robust law alone on θ0, as without the section (for comparing the two).
    #[serde(default = "yes")]
    pub enabled: bool,
    pub gamma: GammaSpec,
    /// The projection set, in the form of `controller.rho`: θ̂ stays in θ0 ± this box.
    pub bounds: RhoSpec,
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Diagonal of the control gain K_c (1/s).
    pub k_c: [f64; 6],
    /// Diagonal of K_ξ (N m s/rad), one per joint. Arms only.
    #[serde(default)]
    pub k_xi: Option<Vec<f64>>,
    /// The saturation-type auxiliary input u_s of eq. (44); off gives the nominal law (38).
    /// Puma only.
    #[serde(default)]
    pub robust: Option<bool>,
    /// Boundary-layer width ε_i, the same for every parameter. Puma only.
    #[serde(default)]
    pub epsilon: Option<f64>,
    /// The uncertainty bound ρ of eq. (35). Puma only.
    #[serde(default)]
    pub rho: Option<RhoSpec>,
    /// The parameter update; absent, the law uses θ0 throughout. Puma only.
    #[serde(default)]
    pub adaptation: Option<AdaptationSpec>,
    /// Above this 1-norm condition number of J_b the controller holds (gravity compensation
    /// and damping) instead of inverting J_b.
    #[serde(default = "default_jacobian_condition")]
    pub jacobian_condition_limit: f64,
    /// Joint damping of the hold mode (gravity compensation plus damping), N m s/rad, one
    /// per joint; absent, the Puma's [30, 30, 30, 3, 3, 3] (required for a URDF arm).
    #[serde(default)]
    pub hold_damping: Option<Vec<f64>>,
    /// A redundant arm's (more than 6 joints) null-space task: the self-motion is damped
    /// toward `rest_q_deg` (default `plant.initial_q_deg`) at `null_space_gain` (1/s,
    /// default 1).
    #[serde(default)]
    pub null_space_gain: Option<f64>,
    /// The redundant arm's rest posture (degrees), one per joint.
    #[serde(default)]
    pub rest_q_deg: Option<Vec<f64>>,
    /// A joint closer than this to its limit (deg) is not driven further: the controller
    /// holds the posture instead (0: no margin, the limit itself).
    #[serde(default = "default_limit_margin")]
    pub joint_limit_margin_deg: f64,
    /// λ (1/s) of the posture hold (vision lost, joint limit): the robust law with the
    /// reference velocity q̇_r = −λ (q − q_hold) in place of the visual one.
    #[serde(default = "default_posture_gain")]
    pub posture_hold_gain: f64,
}

fn default_limit_margin() -> f64 {
    5.0
}
fn default_posture_gain() -> f64 {
    5.0
}

fn default_jacobian_condition() -> f64 {
    DEFAULT_JACOBIAN_CONDITION_LIMIT.min(1e3)
}
const PUMA_HOLD_DAMPING: [f64; 6] = [30.0, 30.0, 30.0, 3.0, 3.0, 3.0];

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DeadlineSpec {
    /// JointState k published → TorqueCommand k received at the plant.
    #[serde(default = "default_torque_deadline")]
    pub torque_us: u32,
    /// Camera capture → PoseEstimate published.
    #[serde(default = "default_vision_deadline")]
    pub vision_us: u32,
    /// The controller holds the arm's posture (as for vision lost) when its newest estimate
    /// is older than this.
    #[serde(default = "default_estimate_deadline")]
    pub estimate_us: u32,
    /// Realtime warm-up: for this long after START the deadlines are measured into their own
    /// histograms and a miss neither counts against the budget nor leads to the safe stop
    /// (caches, page tables and the first wake-ups settle).
    #[serde(default = "default_warmup")]
    pub warmup_ms: u32,
    /// Consecutive torque misses after which the plant enters its safe stop.
    #[serde(default = "default_safe_stop")]
    pub safe_stop_after: u32,
    /// Total misses a run may have and still pass.
    #[serde(default = "default_miss_budget")]
    pub miss_budget: u64,
}

fn default_torque_deadline() -> u32 {
    900
}
fn default_vision_deadline() -> u32 {
    40_000
}
fn default_estimate_deadline() -> u32 {
    5_000
}
fn default_warmup() -> u32 {
    50
}
fn default_safe_stop() -> u32 {
    20
}
fn default_miss_budget() -> u64 {
    100
}
fn default_deadlines() -> DeadlineSpec {
    DeadlineSpec {
        torque_us: default_torque_deadline(),
        vision_us: default_vision_deadline(),
        estimate_us: default_estimate_deadline(),
        warmup_ms: default_warmup(),
        safe_stop_after: default_safe_stop(),
        miss_budget: default_miss_budget(),
    }
}

/// What the executive does when a process dies, exits before the end, or is found hung.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum OnFailure {
    /// Orderly stop of the rest, the robot in its safe stop.
    #[default]
    Stop,
    /// Start the observer or controller again; it rejoins the run under way and the plant
    /// leaves its safe stop once it answers (the plant itself is never restarted: the robot's
    /// state died with it).
    Restart,
}

impl std::fmt::Display for OnFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OnFailure::Stop => "stop",
            OnFailure::Restart => "restart",
        })
    }
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SupervisionSpec {
    /// `stop` (an orderly stop of the rest, the robot in its safe stop) or `restart` (the
    /// observer or controller is started again and rejoins).
    #[serde(default)]
    pub on_failure: OnFailure,
    /// Restarts allowed over the whole run (all processes together); one more failure stops.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// A live process whose heartbeat (10 Hz) is silent this long is reported (the run goes
    /// on: a short stall is ridden out by the others' reactions).
    #[serde(default = "default_heartbeat_timeout")]
    pub heartbeat_timeout_ms: u32,
    /// Silent this long, it is declared hung: killed (SIGKILL) and treated as dead, so
    /// `on_failure` applies.
    #[serde(default = "default_hung_after")]
    pub hung_after_ms: u32,
    /// On a STOP before the end (a failure, or the user), the plant enters its safe stop and
    /// keeps the robot in it, still publishing its state, this long before it ends the run.
    #[serde(default = "default_stop_hold")]
    pub stop_hold_ms: u32,
}

impl Default for SupervisionSpec {
    /// A scenario's `[supervision]` when the file has none.
    fn default() -> Self {
        default_supervision()
    }
}

fn default_max_restarts() -> u32 {
    3
}
fn default_heartbeat_timeout() -> u32 {
    300
}
fn default_hung_after() -> u32 {
    2000
}
fn default_stop_hold() -> u32 {
    250
}
fn default_supervision() -> SupervisionSpec {
    SupervisionSpec {
        on_failure: OnFailure::Stop,
        max_restarts: default_max_restarts(),
        heartbeat_timeout_ms: default_heartbeat_timeout(),
        hung_after_ms: default_hung_after(),
        stop_hold_ms: default_stop_hold(),
    }
}

/// `[vision]`: when the estimate counts as lost, what follows, and how it comes back.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct VisionSpec {
    /// No frame accepted for this long (s): the observer reports VISION_LOST and the
    /// controller holds the arm's posture.
    pub lost_after_s: f64,
    /// The controller's vision hold kept up this long (s) puts the plant in its safe stop.
    pub safe_stop_after_s: f64,
    /// After a loss or a re-initialisation: frames accepted in a row before the estimate
    /// counts as settled and the controller tracks again.
    pub settle_frames: u32,
    /// Frames in a row that fail the residual gate (`observer.max_residual_px`) before the
    /// estimate is re-initialised from the frame itself (a pose from its points).
    pub reinit_after: u32,
    /// u_e = K_e y acts this long (s) after the frame that set it, then drops to zero;
    /// absent, 1 / max K_e: the time at which the held correction has applied the whole
    /// error the frame measured.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correction_hold_s: Option<f64>,
}

impl Default for VisionSpec {
    fn default() -> Self {
        Self {
            lost_after_s: 0.2,
            safe_stop_after_s: 6.0,
            settle_frames: 5,
            reinit_after: 3,
            correction_hold_s: None,
        }
    }
}

/// [`VisionSpec`] in plant ticks, as the observer, controller and plant count it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VisionTicks {
    pub correction_hold: u64,
    pub lost_after: u64,
    pub safe_stop_after: u64,
    pub settle_frames: u32,
    pub reinit_after: u32,
}

impl VisionSpec {
    /// `[vision]`.
    fn validate(&self) -> Result<(), ScenarioError> {
        positive("vision.lost_after_s", self.lost_after_s)?;
        positive("vision.safe_stop_after_s", self.safe_stop_after_s)?;
        if let Some(h) = self.correction_hold_s {
            positive("vision.correction_hold_s", h)?;
        }
        for (key, n) in [
            ("vision.settle_frames", self.settle_frames),
            ("vision.reinit_after", self.reinit_after),
        ] {
            if n == 0 {
                return Err(err(key, "must be at least 1"));
            }
        }
        Ok(())
    }
}

/// What counts as converged (the report's pass/fail).
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConvergenceSpec {
    /// The final position error (m) must be at most this.
    pub position_m: f64,
    /// The final rotation error (degrees) must be at most this.
    pub rotation_deg: f64,
}

fn default_convergence() -> ConvergenceSpec {
    ConvergenceSpec {
        position_m: 2e-3,
        rotation_deg: 0.2,
    }
}

#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// The scenario's name: default output folders are named after it.
    pub name: String,
    /// Free text, shown by `executive check`.
    #[serde(default)]
    pub description: String,
    /// How long the run lasts (simulated seconds).
    pub duration_s: f64,
    /// `[plant]`: the robot (or the free camera) and how the truth differs from the model.
    pub plant: PlantSpec,
    /// `[camera]`: the pinhole camera's intrinsics, rate, latency and imperfections.
    pub camera: CameraSpec,
    /// `[target]`: the object the camera looks at.
    pub target: TargetSpec,
    /// The desired relative pose g_d = (p_d, R_d) of the target in the camera frame.
    pub goal: PoseSpec,
    /// `[observer]`: the visual motion observer of eqs. (17) and (23).
    pub observer: ObserverSpec,
    /// `[controller]`: the passivity-based visual feedback and the robust torque law.
    pub controller: ControllerSpec,
    /// `[deadlines]`: the loop's deadlines and what a miss leads to.
    #[serde(default = "default_deadlines")]
    pub deadlines: DeadlineSpec,
    /// `[convergence]`: what counts as converged.
    #[serde(default = "default_convergence")]
    pub convergence: ConvergenceSpec,
    /// `[supervision]`: what the executive does when a process fails.
    #[serde(default = "default_supervision")]
    pub supervision: SupervisionSpec,
    /// What happens when the camera loses its target.
    #[serde(default)]
    pub vision: VisionSpec,
    /// Faults to inject during the run (also from `executive run --fault`).
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    /// `[output]`: what a run writes, and how much of it.
    #[serde(default)]
    pub output: OutputSpec,
}

/// What a run writes to its output folder, and how much of it.
#[cfg_attr(feature = "reference", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// run.mcap is split into files of about this size (MiB): run.mcap, run.1.mcap, ...,
    /// each a complete MCAP file.
    pub log_file_mb: u32,
    /// Keep only the newest this many log files (0: all of them).
    pub log_keep_files: u32,
    /// trajectory.csv has a row for every tick up to this many ticks; a longer run gets
    /// evenly fewer rows, at most this many (0: no trajectory.csv).
    pub trajectory_max_rows: u64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            log_file_mb: 1024,
            log_keep_files: 0,
            trajectory_max_rows: 120_000,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The validated scenario.

/// The robot side of a validated scenario.
#[derive(Clone, Debug)]
pub struct Arm {
    /// The robot's name (`puma560`, or the URDF's `<robot name>`) and its joints' names.
    pub name: String,
    pub joint_names: Vec<String>,
    /// The controller's nominal model θ0 (the published table, or the URDF's).
    pub nominal: Model,
    /// The plant's true robot θ.
    pub truth: Model,
    pub q0: JointVector,
    /// ρ of eq. (35), per component of θ.
    pub rho: Theta,
    /// ε of eq. (44), per component of θ.
    pub epsilon: Theta,
    /// Diagonal of K_ξ.
    pub k_xi: JointVector,
    /// The torque limit (N m) of plant and controller, and the hold mode's joint damping.
    pub torque_limit: JointVector,
    pub hold_damping: JointVector,
    /// The null-space task of a redundant arm (unused for n ≤ 6): k_n (1/s), q_rest.
    pub null_space_gain: f64,
    pub rest_q: JointVector,
    pub robust: bool,
    /// The parameter update, when `[controller.adaptation]` is given.
    pub adaptation: Option<Adaptation>,
}

/// The parameter update of the torque law: θ̂ starts at θ0, moves by −h Γ Yᵀξ each period the
/// law runs, and is clipped to `[lower, upper]` (the projection onto a box, which for a
/// diagonal Γ is the Γ⁻¹-weighted one: with θ in the box it never increases ½θ̃ᵀΓ⁻¹θ̃).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptation {
    /// Γ's diagonal.
    pub gamma: Theta,
    pub lower: Theta,
    pub upper: Theta,
}

/// A scenario that passed every check. Construct with [`Scenario::load`] or
/// [`Scenario::from_toml`].
#[derive(Clone, Debug)]
pub struct Scenario {
    pub spec: ScenarioSpec,
    pub intrinsics: Intrinsics,
    pub target: Target,
    /// g_wo.
    pub target_pose: RigidMotion,
    /// g_d.
    pub goal: RigidMotion,
    /// Some for an arm (the Puma or a URDF's), none for the free camera.
    pub arm: Option<Arm>,
    /// The camera in the world at t = 0, g_wc(0).
    pub initial_camera: RigidMotion,
    /// The observer's initial estimate of g_co.
    pub initial_estimate: RigidMotion,
    pub ticks: u64,
    pub period_s: f64,
    /// The plant's RK4 steps per period (`plant.substeps`, with `"auto"` resolved).
    pub substeps: u32,
}

/// The fewest joints an arm may have: the camera's six body velocities need as many.
pub const MIN_ARM_JOINTS: usize = 6;

/// K_e times the camera's frame period must stay below this: u_e is held for a frame period,
/// and a larger product makes the held correction diverge.
pub const MAX_KE_TIMES_FRAME_PERIOD: f64 = 2.0;

/// Longest scenario name: it becomes a folder name (`runs/<name>-<mode>`) and a log field.
pub const MAX_NAME_LEN: usize = 64;

/// A scenario name is an identifier, not a path: letters, digits and `._-`, 1 to
/// [`MAX_NAME_LEN`] characters, not starting with a dot (so never `..`, `/`, a newline or a
/// hidden folder).
fn check_name(name: &str) -> Result<(), ScenarioError> {
    if name.trim().is_empty() {
        return Err(err("name", "must not be empty"));
    }
    if name.len() > MAX_NAME_LEN {
        return Err(err(
            "name",
            format!("is {} bytes long; at most {MAX_NAME_LEN}", name.len()),
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-')))
    {
        return Err(err(
            "name",
            format!(
                "{c:?} is not allowed: only letters, digits, `.`, `_` and `-` (the name becomes a folder name)"
            ),
        ));
    }
    if name.starts_with('.') {
        return Err(err("name", "must not start with a dot"));
    }
    Ok(())
}

impl Scenario {
    /// The same scenario with another `duration_s`, validated again.
    pub fn with_duration(&self, duration_s: f64) -> Result<Self, ScenarioError> {
        let mut spec = self.spec.clone();
        spec.duration_s = duration_s;
        Self::validate(spec)
    }

    /// The scenario as TOML (what a run folder keeps, and what the processes of an
    /// `executive run` load, with the command line's overrides applied).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.spec).unwrap_or_default()
    }

    /// The scenario file at `path`; a relative `plant.urdf.path` is taken from its folder.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        Self::parse(&text, path.parent())
    }

    /// A scenario from its text; a relative `plant.urdf.path` is taken from the current
    /// directory.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        Self::parse(text, None)
    }

    fn parse(text: &str, folder: Option<&Path>) -> Result<Self, ScenarioError> {
        // toml's message names the field; add the line and its text.
        let located = |e: &toml::de::Error| {
            let at = e.span().map(|sp| {
                let line = text[..sp.start.min(text.len())].matches('\n').count() + 1;
                let src = bounded(
                    text.lines().nth(line - 1).unwrap_or("").trim().to_string(),
                    MAX_LINE_ECHO,
                );
                format!("line {line} (`{src}`): ")
            });
            format!("{}{}", at.unwrap_or_default(), e.message().trim_end())
        };
        let de = toml::Deserializer::parse(text).map_err(|e| err("", located(&e)))?;
        // The path to what failed to deserialise is the key the error names.
        let mut spec: ScenarioSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            let key = if key == "." { String::new() } else { key };
            err(key, located(e.inner()))
        })?;
        if let Some(u) = spec.plant.urdf.as_mut() {
            let joined = match folder {
                Some(f) if u.path.is_relative() => f.join(&u.path),
                _ => u.path.clone(),
            };
            u.path = std::path::absolute(&joined)
                .map_err(|e| err("plant.urdf.path", format!("{}: {e}", joined.display())))?;
        }
        Self::validate(spec)
    }

    /// Checks every section (each error names its key) and derives the run's model, camera
    /// and target from them.
    pub fn validate(spec: ScenarioSpec) -> Result<Self, ScenarioError> {
        check_name(&spec.name)?;
        spec.output.validate()?;
        positive("duration_s", spec.duration_s)?;
        let p = &spec.plant;
        let (period_s, ticks) = p.timing(spec.duration_s)?;
        p.validate()?;
        let c = &spec.camera;
        let intrinsics = c.validate(p.period_us)?;
        let (target, target_pose) = spec.target.validate()?;
        pose_finite("goal", &spec.goal)?;
        let goal = spec.goal.to_motion();
        all_visible("goal", &intrinsics, &goal, &target)?;
        let o = &spec.observer;
        o.validate(c.rate_hz)?;
        let (arm, initial_camera, substeps) = body(&spec)?;
        for (i, k) in spec.controller.k_c.iter().enumerate() {
            positive(&format!("controller.k_c[{i}]"), *k)?;
        }
        let g_co = initial_camera.inverse().compose(&target_pose);
        all_visible("target", &intrinsics, &g_co, &target)?;
        let initial_estimate = o.initial_estimate.validate(&g_co)?;
        for (i, f) in spec.faults.iter().enumerate() {
            f.validate(i, spec.duration_s)?;
        }
        positive("convergence.position_m", spec.convergence.position_m)?;
        positive("convergence.rotation_deg", spec.convergence.rotation_deg)?;
        spec.deadlines.validate(p.period_us)?;
        spec.supervision.validate()?;
        spec.vision.validate()?;
        // A loss must be longer than the wait for a frame: a frame period plus the latency.
        let frame_wait = ticks_per_frame(c.rate_hz, 1.0) + c.latency_s;
        if spec.vision.lost_after_s <= frame_wait {
            return Err(err(
                "vision.lost_after_s",
                format!(
                    "{} s is not longer than a frame period plus the latency ({frame_wait:.4} s): every frame would come after a loss",
                    spec.vision.lost_after_s
                ),
            ));
        }
        let m = spec.controller.joint_limit_margin_deg;
        if !(m.is_finite() && (0.0..90.0).contains(&m)) {
            return Err(err(
                "controller.joint_limit_margin_deg",
                format!("must be in [0, 90), got {m}"),
            ));
        }
        positive(
            "controller.posture_hold_gain",
            spec.controller.posture_hold_gain,
        )?;
        Ok(Scenario {
            intrinsics,
            target,
            target_pose,
            goal,
            arm,
            initial_camera,
            initial_estimate,
            ticks,
            period_s,
            substeps,
            spec,
        })
    }

    /// The true relative pose at t = 0.
    pub fn initial_relative_pose(&self) -> RigidMotion {
        self.initial_camera.inverse().compose(&self.target_pose)
    }

    /// The number of joints: the arm's, or 6 for the free camera (its velocity command).
    pub fn dof(&self) -> usize {
        self.arm.as_ref().map_or(6, |a| a.nominal.dof())
    }

    /// K_e as a vector (its diagonal).
    pub fn k_e(&self) -> Vector6<f64> {
        Vector6::from_column_slice(&self.spec.observer.k_e)
    }

    /// `[vision]` in plant ticks; the correction hold's default is 1 / max K_e.
    pub fn vision_ticks(&self) -> VisionTicks {
        let v = &self.spec.vision;
        let ticks = |s: f64| (s / self.period_s).round().max(1.0) as u64;
        VisionTicks {
            correction_hold: ticks(v.correction_hold_s.unwrap_or(1.0 / self.k_e().max())),
            lost_after: ticks(v.lost_after_s),
            safe_stop_after: ticks(v.safe_stop_after_s),
            settle_frames: v.settle_frames,
            reinit_after: v.reinit_after,
        }
    }

    /// The camera's frame period (s).
    pub fn frame_period_s(&self) -> f64 {
        ticks_per_frame(self.spec.camera.rate_hz, 1.0)
    }

    /// The camera's frame period in plant ticks ([`ticks_per_frame`]).
    pub fn ticks_per_frame(&self) -> f64 {
        ticks_per_frame(self.spec.camera.rate_hz, self.period_s)
    }

    /// The most plant ticks between two captures (a frame period, rounded up).
    pub fn max_ticks_between_frames(&self) -> u64 {
        self.ticks_per_frame().ceil() as u64
    }

    /// The realtime warm-up (`deadlines.warmup_ms`) in whole plant ticks: the ticks whose
    /// deadline misses neither count against the budget nor lead to the safe stop.
    pub fn warmup_ticks(&self) -> u64 {
        u64::from(self.spec.deadlines.warmup_ms) * 1000
            / u64::from(self.spec.plant.period_us.max(1))
    }

    /// The camera's latency in whole plant ticks (rounded up: a frame is published at the
    /// first tick at or after capture + latency).
    pub fn latency_ticks(&self) -> u64 {
        (self.spec.camera.latency_s / self.period_s - 1e-9)
            .ceil()
            .max(0.0) as u64
    }
}

impl OutputSpec {
    /// `[output]`.
    fn validate(&self) -> Result<(), ScenarioError> {
        let out = self;
        if !(1..=1 << 20).contains(&out.log_file_mb) {
            return Err(err(
                "output.log_file_mb",
                format!("must be in 1..=1048576 (MiB), got {}", out.log_file_mb),
            ));
        }
        if out.trajectory_max_rows > 100_000_000 {
            return Err(err(
                "output.trajectory_max_rows",
                format!("must be at most 1e8, got {}", out.trajectory_max_rows),
            ));
        }
        Ok(())
    }
}

impl PlantSpec {
    /// The period and the number of ticks of a run of `duration_s`.
    fn timing(&self, duration_s: f64) -> Result<(f64, u64), ScenarioError> {
        let p = self;
        if !(100..=100_000).contains(&p.period_us) {
            return Err(err(
                "plant.period_us",
                format!("must be in 100..=100000, got {}", p.period_us),
            ));
        }
        if let Substeps::Count(n) = p.substeps
            && !(1..=100).contains(&n)
        {
            return Err(err(
                "plant.substeps",
                format!("must be in 1..=100 or \"auto\", got {n}"),
            ));
        }
        let period_s = f64::from(p.period_us) * 1e-6;
        let ticks = (duration_s / period_s).round() as u64;
        if ticks == 0 || ticks > 100_000_000 {
            return Err(err(
                "duration_s",
                format!("gives {ticks} ticks; must be 1..=1e8"),
            ));
        }
        Ok((period_s, ticks))
    }
}

impl PlantSpec {
    /// `[plant]`, beyond its timing and its kind.
    fn validate(&self) -> Result<(), ScenarioError> {
        let p = self;
        pose_finite("plant.mount", &p.mount)?;
        for (i, t) in p.torque_limit_nm.iter().flatten().enumerate() {
            positive(&format!("plant.torque_limit_nm[{i}]"), *t)?;
        }
        for (i, s) in p.truth.mass_scale.iter().flatten().enumerate() {
            positive(&format!("plant.truth.mass_scale[{i}]"), *s)?;
        }
        non_negative("plant.truth.payload_kg", p.truth.payload_kg)?;
        Ok(())
    }
}

impl CameraSpec {
    /// `[camera]`: its intrinsics; its rate at most the plant's.
    fn validate(&self, period_us: u32) -> Result<Intrinsics, ScenarioError> {
        let c = self;
        let intrinsics =
            Intrinsics::new(c.fx, c.fy, c.cx, c.cy, c.width, c.height).map_err(|e| match e {
                model::ModelError::InvalidIntrinsics { key, value } => err(
                    format!("camera.{key}"),
                    format!("must be finite and positive, got {value}"),
                ),
                other => err("camera", other.to_string()),
            })?;
        let max_rate = 1e6 / f64::from(period_us);
        if !(c.rate_hz.is_finite() && c.rate_hz > 0.0 && c.rate_hz <= max_rate) {
            return Err(err(
                "camera.rate_hz",
                format!(
                    "must be in (0, {max_rate}] (the plant rate), got {}",
                    c.rate_hz
                ),
            ));
        }
        non_negative("camera.latency_s", c.latency_s)?;
        if c.latency_s > 1.0 {
            return Err(err(
                "camera.latency_s",
                format!("must be at most 1 s, got {}", c.latency_s),
            ));
        }
        non_negative("camera.noise_px", c.noise_px)?;
        non_negative("camera.quantisation_px", c.quantisation_px)?;
        probability("camera.frame_dropout", c.frame_dropout)?;
        probability("camera.point_dropout", c.point_dropout)?;
        Ok(intrinsics)
    }
}

impl TargetSpec {
    /// `[target]`: its points (not all on one line) and its pose.
    fn validate(&self) -> Result<(Target, RigidMotion), ScenarioError> {
        pose_finite("target.pose", &self.pose)?;
        let pts: Vec<Vector3<f64>> = self.points_m.iter().map(|p| Vector3::from(*p)).collect();
        let target = Target::new(&pts).map_err(|e| match e {
            model::ModelError::NonFinite { index, .. } => {
                err(format!("target.points_m[{index}]"), "must be finite")
            }
            other => err("target.points_m", other.to_string()),
        })?;
        if target.is_collinear() {
            return Err(err(
                "target.points_m",
                "the points lie on one line; the pose is not observable",
            ));
        }
        let target_pose = self.pose.to_motion();
        Ok((target, target_pose))
    }
}

impl ObserverSpec {
    /// `[observer]`, its gains against the camera's rate.
    fn validate(&self, rate_hz: f64) -> Result<(), ScenarioError> {
        let o = self;
        for (i, k) in o.k_e.iter().enumerate() {
            positive(&format!("observer.k_e[{i}]"), *k)?;
            if *k / rate_hz >= MAX_KE_TIMES_FRAME_PERIOD {
                return Err(err(
                    format!("observer.k_e[{i}]"),
                    format!(
                        "{k} times the frame period 1/{} s is {:.2}; keep it below {MAX_KE_TIMES_FRAME_PERIOD} (well below, for a smooth estimate)",
                        rate_hz,
                        k / rate_hz
                    ),
                ));
            }
        }
        positive("observer.max_residual_px", o.max_residual_px)?;
        if !(o.condition_limit.is_finite() && o.condition_limit > 1.0) {
            return Err(err(
                "observer.condition_limit",
                format!("must be finite and > 1, got {}", o.condition_limit),
            ));
        }
        Ok(())
    }
}

impl InitialEstimate {
    /// `observer.initial_estimate`, given the true initial relative pose `g_co`.
    fn validate(&self, g_co: &RigidMotion) -> Result<RigidMotion, ScenarioError> {
        let initial_estimate = match *self {
            InitialEstimate::Truth {
                position_error_m,
                rotation_error_deg,
            } => {
                finite3(
                    "observer.initial_estimate.position_error_m",
                    &position_error_m,
                )?;
                finite3(
                    "observer.initial_estimate.rotation_error_deg",
                    &rotation_error_deg,
                )?;
                let w = Vector3::from(rotation_error_deg.map(f64::to_radians));
                RigidMotion::new(
                    g_co.p + Vector3::from(position_error_m),
                    g_co.r * model::se3::exp_so3(&w),
                )
            }
            InitialEstimate::Pose {
                position_m,
                rpy_deg,
            } => {
                let ps = PoseSpec {
                    position_m,
                    rpy_deg,
                };
                pose_finite("observer.initial_estimate", &ps)?;
                ps.to_motion()
            }
        };
        if initial_estimate.p.z <= 0.0 {
            return Err(err(
                "observer.initial_estimate",
                "puts the target behind the camera",
            ));
        }
        Ok(initial_estimate)
    }
}

impl DeadlineSpec {
    /// `[deadlines]`: the torque deadline within one plant period.
    fn validate(&self, period_us: u32) -> Result<(), ScenarioError> {
        let d = self;
        if d.torque_us == 0 || d.torque_us > period_us {
            return Err(err(
                "deadlines.torque_us",
                format!(
                    "must be in 1..={} (one plant period), got {}",
                    period_us, d.torque_us
                ),
            ));
        }
        if d.vision_us == 0 {
            return Err(err("deadlines.vision_us", "must be positive"));
        }
        if d.estimate_us == 0 {
            return Err(err("deadlines.estimate_us", "must be positive"));
        }
        if d.safe_stop_after == 0 {
            return Err(err("deadlines.safe_stop_after", "must be at least 1"));
        }
        Ok(())
    }
}

impl SupervisionSpec {
    /// `[supervision]`.
    fn validate(&self) -> Result<(), ScenarioError> {
        let sv = self;
        if sv.max_restarts > 100 {
            return Err(err(
                "supervision.max_restarts",
                format!("must be in 0..=100, got {}", sv.max_restarts),
            ));
        }
        if !(200..=60_000).contains(&sv.heartbeat_timeout_ms) {
            return Err(err(
                "supervision.heartbeat_timeout_ms",
                format!(
                    "must be in 200..=60000 (two heartbeats at least), got {}",
                    sv.heartbeat_timeout_ms
                ),
            ));
        }
        if sv.stop_hold_ms > 10_000 {
            return Err(err(
                "supervision.stop_hold_ms",
                format!("must be in 0..=10000, got {}", sv.stop_hold_ms),
            ));
        }
        if sv.hung_after_ms < sv.heartbeat_timeout_ms || sv.hung_after_ms > 600_000 {
            return Err(err(
                "supervision.hung_after_ms",
                format!(
                    "must be in supervision.heartbeat_timeout_ms ({})..=600000, got {}",
                    sv.heartbeat_timeout_ms, sv.hung_after_ms
                ),
            ));
        }
        Ok(())
    }
}

/// The robot the kind names, and the camera's initial pose: an arm from its initial joint
/// angles, the free camera from its pose.
fn body(spec: &ScenarioSpec) -> Result<(Option<Arm>, RigidMotion, u32), ScenarioError> {
    let p = &spec.plant;
    if p.kind != PlantKind::Urdf && p.urdf.is_some() {
        return Err(err("plant.urdf", "only for kind = \"urdf\""));
    }
    Ok(match p.kind {
        PlantKind::Puma560 | PlantKind::Urdf => {
            if p.initial_camera.is_some() {
                return Err(err(
                    "plant.initial_camera",
                    "only for kind = \"free-camera\"; an arm starts from plant.initial_q_deg",
                ));
            }
            let arm = build_arm(p, &spec.controller)?;
            let h = f64::from(p.period_us) * 1e-6;
            let (_, substeps) = stability::check(&arm, h, p.substeps)?;
            let kin = arm
                .truth
                .kinematics(&arm.q0)
                .map_err(|e| err("plant.initial_q_deg", e.to_string()))?;
            let camera = *kin.camera();
            (Some(arm), camera, substeps)
        }
        PlantKind::FreeCamera => {
            for (key, set) in [
                ("plant.initial_q_deg", p.initial_q_deg.is_some()),
                ("plant.torque_limit_nm", p.torque_limit_nm.is_some()),
                ("plant.truth.mass_scale", p.truth.mass_scale.is_some()),
            ] {
                if set {
                    return Err(err(key, "only for an arm (kind = \"puma560\" or \"urdf\")"));
                }
            }
            let c = &spec.controller;
            for (key, set) in [
                ("controller.k_xi", c.k_xi.is_some()),
                ("controller.robust", c.robust.is_some()),
                ("controller.epsilon", c.epsilon.is_some()),
                ("controller.rho", c.rho.is_some()),
                ("controller.adaptation", c.adaptation.is_some()),
                ("controller.hold_damping", c.hold_damping.is_some()),
            ] {
                if set {
                    return Err(err(
                        key,
                        "only for an arm; the free camera is driven by u_c = K_c B(p_d) e_c alone",
                    ));
                }
            }
            if spec.observer.velocity_input != VelocityInput::Commanded {
                return Err(err(
                    "observer.velocity_input",
                    "must be \"commanded\" for the free camera, which has no joints to measure",
                ));
            }
            let Some(pose) = &p.initial_camera else {
                return Err(err(
                    "plant.initial_camera",
                    "is required for kind = \"free-camera\"",
                ));
            };
            pose_finite("plant.initial_camera", pose)?;
            // The free camera integrates its velocity exactly: nothing for "auto" to judge.
            let substeps = match p.substeps {
                Substeps::Count(n) => n,
                Substeps::Auto => 1,
            };
            (None, pose.to_motion(), substeps)
        }
    })
}

/// The nominal robot the kind names, with its joint names and its default torque limit.
fn nominal_robot(
    plant: &PlantSpec,
    mount: RigidMotion,
) -> Result<(Model, String, Vec<String>, Option<Vec<f64>>), ScenarioError> {
    match (&plant.kind, &plant.urdf) {
        (PlantKind::Urdf, Some(u)) => {
            let r = model::robot::UrdfRobot::load(&u.path, &u.base_link, &u.tip_link, mount)
                .map_err(|e| {
                    let key = match e {
                        model::robot::UrdfError::UnknownLink { role: "base", .. } => {
                            "plant.urdf.base_link"
                        }
                        model::robot::UrdfError::UnknownLink { role: "tip", .. }
                        | model::robot::UrdfError::NotAChain { .. } => "plant.urdf.tip_link",
                        _ => "plant.urdf.path",
                    };
                    err(key, e.to_string())
                })?;
            if r.model.dof() < MIN_ARM_JOINTS {
                return Err(err(
                    "plant.urdf.tip_link",
                    format!(
                        "the chain has {} joints; the camera's 6 velocities need at least {MIN_ARM_JOINTS}",
                        r.model.dof()
                    ),
                ));
            }
            let n = r.model.dof();
            let effort = r.effort_limit[..n]
                .iter()
                .all(|e| e.is_finite())
                .then(|| r.effort_limit[..n].to_vec());
            Ok((r.model, r.name, r.joint_names, effort))
        }
        (PlantKind::Urdf, None) => Err(err("plant.urdf", "is required for kind = \"urdf\"")),
        _ => Ok((
            Model::puma560(mount),
            "puma560".to_string(),
            (1..=6).map(|j| format!("joint{j}")).collect(),
            Some(PUMA_TORQUE_LIMIT.to_vec()),
        )),
    }
}

/// `key`'s list, one value per joint of an arm of `n`, as a joint vector (zero padding).
fn per_joint(key: &str, values: &[f64], n: usize) -> Result<JointVector, ScenarioError> {
    if values.len() != n {
        return Err(err(
            key,
            format!(
                "has {} entries; the arm has {n} joints, one each",
                values.len()
            ),
        ));
    }
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(err(format!("{key}[{i}]"), "must be finite"));
        }
    }
    Ok(JointVector::from_fn(
        |j, _| if j < n { values[j] } else { 0.0 },
    ))
}

fn build_arm(plant: &PlantSpec, controller: &ControllerSpec) -> Result<Arm, ScenarioError> {
    let mount = plant.mount.to_motion();
    let (nominal, name, joint_names, effort) = nominal_robot(plant, mount)?;
    let n = nominal.dof();
    let kind = if plant.kind == PlantKind::Urdf {
        "urdf"
    } else {
        "puma560"
    };
    let required = |key: &str| err(key, format!("is required for kind = \"{kind}\""));
    let q0 = initial_posture(plant, &nominal, kind)?;
    let truth = true_robot(plant, &nominal)?;
    let torque_limit = match (&plant.torque_limit_nm, &effort) {
        (Some(t), _) | (None, Some(t)) => per_joint("plant.torque_limit_nm", t, n)?,
        (None, None) => {
            return Err(err(
                "plant.torque_limit_nm",
                "is required: the URDF gives no effort limit for some joint",
            ));
        }
    };
    let hold_damping = match (&controller.hold_damping, plant.kind) {
        (Some(d), _) => per_joint("controller.hold_damping", d, n)?,
        (None, PlantKind::Puma560) => per_joint("controller.hold_damping", &PUMA_HOLD_DAMPING, n)?,
        (None, _) => return Err(required("controller.hold_damping")),
    };
    for j in 0..n {
        non_negative(&format!("controller.hold_damping[{j}]"), hold_damping[j])?;
    }
    let (k_xi, robust, epsilon, rho_spec) = robust_law(controller, n, kind)?;
    starts_regular(controller, &nominal, &q0)?;
    let rho = rho_bound(
        "controller.rho",
        rho_spec,
        &nominal,
        &truth,
        plant.truth.physical_link3,
    )?;
    // Checked even when switched off, so that switching it on cannot reveal an error.
    let adaptation = match &controller.adaptation {
        Some(a) => {
            Some(adaptation(a, &nominal, &truth, plant.truth.physical_link3)?).filter(|_| a.enabled)
        }
        None => None,
    };
    let (null_space_gain, rest_q) = null_space(controller, n, &q0, &nominal)?;
    // Only the arm's own parameters are uncertain (or adapt); the padding's stay zero.
    let arm_part = |t: Theta| Theta::from_fn(|i, _| if i < 12 * n { t[i] } else { 0.0 });
    Ok(Arm {
        name,
        joint_names,
        nominal,
        truth,
        q0,
        rho: arm_part(rho),
        // ε stays positive on the padding too: there u_s = −ρ s/ε with ρ = s = 0 is 0.
        epsilon: Theta::from_element(epsilon),
        k_xi,
        torque_limit,
        hold_damping,
        null_space_gain,
        rest_q,
        robust,
        adaptation,
    })
}

/// `plant.initial_q_deg`: one per joint, within the joint's limits; in radians.
fn initial_posture(
    plant: &PlantSpec,
    nominal: &Model,
    kind: &str,
) -> Result<JointVector, ScenarioError> {
    let n = nominal.dof();
    let required = |key: &str| err(key, format!("is required for kind = \"{kind}\""));
    let q_deg = plant
        .initial_q_deg
        .as_ref()
        .ok_or_else(|| required("plant.initial_q_deg"))?;
    let q0 = per_joint("plant.initial_q_deg", q_deg, n)?.map(f64::to_radians);
    for j in 0..n {
        if q0[j] < nominal.q_min[j] || q0[j] > nominal.q_max[j] {
            return Err(err(
                format!("plant.initial_q_deg[{j}]"),
                format!(
                    "{} is outside the joint's limits [{}, {}]",
                    q_deg[j],
                    nominal.q_min[j].to_degrees().round(),
                    nominal.q_max[j].to_degrees().round()
                ),
            ));
        }
    }
    Ok(q0)
}

/// `[plant.truth]`: the nominal arm perturbed (mass scales, payload, the physical link 3).
fn true_robot(plant: &PlantSpec, nominal: &Model) -> Result<Model, ScenarioError> {
    let n = nominal.dof();
    if plant.truth.physical_link3 && plant.kind != PlantKind::Puma560 {
        return Err(err(
            "plant.truth.physical_link3",
            "only for kind = \"puma560\"",
        ));
    }
    let ones = vec![1.0; n];
    let mass_scale = per_joint(
        "plant.truth.mass_scale",
        plant.truth.mass_scale.as_ref().unwrap_or(&ones),
        n,
    )?;
    let pert = Perturbation {
        mass_scale: std::array::from_fn(|j| if j < n { mass_scale[j] } else { 1.0 }),
        payload_kg: plant.truth.payload_kg,
        physical_link3: plant.truth.physical_link3,
    };
    nominal
        .perturbed(&pert)
        .map_err(|e| err("plant.truth", e.to_string()))
}

/// `controller.k_xi` (positive, one per joint), `robust`, `epsilon` (positive) and `rho`.
fn robust_law(
    controller: &ControllerSpec,
    n: usize,
    kind: &str,
) -> Result<(JointVector, bool, f64, RhoSpec), ScenarioError> {
    let required = |key: &str| err(key, format!("is required for kind = \"{kind}\""));
    let k_xi = controller
        .k_xi
        .as_ref()
        .ok_or_else(|| required("controller.k_xi"))?;
    let k_xi = per_joint("controller.k_xi", k_xi, n)?;
    let robust = controller
        .robust
        .ok_or_else(|| required("controller.robust"))?;
    let epsilon = controller
        .epsilon
        .ok_or_else(|| required("controller.epsilon"))?;
    let rho_spec = controller.rho.ok_or_else(|| required("controller.rho"))?;
    for i in 0..n {
        positive(&format!("controller.k_xi[{i}]"), k_xi[i])?;
    }
    positive("controller.epsilon", epsilon)?;
    Ok((k_xi, robust, epsilon, rho_spec))
}

/// `controller.jacobian_condition_limit` (finite, > 1), and the body Jacobian at the initial
/// posture within it.
fn starts_regular(
    controller: &ControllerSpec,
    nominal: &Model,
    q0: &JointVector,
) -> Result<(), ScenarioError> {
    let n = nominal.dof();
    if !(controller.jacobian_condition_limit.is_finite()
        && controller.jacobian_condition_limit > 1.0)
    {
        return Err(err(
            "controller.jacobian_condition_limit",
            format!(
                "must be finite and > 1, got {}",
                controller.jacobian_condition_limit
            ),
        ));
    }
    let jb = nominal
        .kinematics(q0)
        .map_err(|e| err("plant.initial_q_deg", e.to_string()))?
        .body_jacobian();
    if let Err(e) = jacobian_inverse(&jb, n, controller.jacobian_condition_limit) {
        return Err(err(
            "plant.initial_q_deg",
            format!("starts at a singular configuration: {e}"),
        ));
    }
    Ok(())
}

/// `controller.null_space_gain` and `controller.rest_q_deg`: for an arm of more than 6
/// joints only; the rest posture within the joint limits.
fn null_space(
    controller: &ControllerSpec,
    n: usize,
    q0: &JointVector,
    nominal: &Model,
) -> Result<(f64, JointVector), ScenarioError> {
    if n <= 6 {
        for (key, set) in [
            (
                "controller.null_space_gain",
                controller.null_space_gain.is_some(),
            ),
            ("controller.rest_q_deg", controller.rest_q_deg.is_some()),
        ] {
            if set {
                return Err(err(
                    key,
                    format!("only for an arm of more than 6 joints (this one has {n})"),
                ));
            }
        }
        return Ok((0.0, *q0));
    }
    let gain = controller.null_space_gain.unwrap_or(1.0);
    non_negative("controller.null_space_gain", gain)?;
    let rest = match &controller.rest_q_deg {
        Some(deg) => per_joint("controller.rest_q_deg", deg, n)?.map(f64::to_radians),
        None => *q0,
    };
    for j in 0..n {
        if rest[j] < nominal.q_min[j] || rest[j] > nominal.q_max[j] {
            return Err(err(
                format!("controller.rest_q_deg[{j}]"),
                "is outside the joint's limits",
            ));
        }
    }
    Ok((gain, rest))
}

/// `[controller.adaptation]` checked: every Γ finite and non-negative, at least one positive;
/// the projection box as `controller.rho`'s.
fn adaptation(
    a: &AdaptationSpec,
    nominal: &Model,
    truth: &Model,
    physical_link3: bool,
) -> Result<Adaptation, ScenarioError> {
    let g = &a.gamma;
    for (key, v) in [
        ("mass", g.mass),
        ("first_moment", g.first_moment),
        ("inertia", g.inertia),
        ("armature", g.armature),
        ("viscous", g.viscous),
    ] {
        non_negative(&format!("controller.adaptation.gamma.{key}"), v)?;
    }
    let gamma = g.diagonal();
    if gamma.iter().all(|x| *x == 0.0) {
        return Err(err(
            "controller.adaptation.gamma",
            "every gain is 0: nothing would adapt (leave [controller.adaptation] out instead)",
        ));
    }
    let theta0 = nominal.dynamics.theta();
    let half = rho_bound(
        "controller.adaptation.bounds",
        a.bounds,
        nominal,
        truth,
        physical_link3,
    )?;
    Ok(Adaptation {
        gamma,
        lower: theta0 - half,
        upper: theta0 + half,
    })
}

/// ρ of eq. (44), the bound on |θ − θ0| the robust term is given: exact (a factor of the
/// true difference) or a box of mass scale and payload around the nominal θ0.
fn rho_bound(
    key: &str,
    rho_spec: RhoSpec,
    nominal: &Model,
    truth: &Model,
    physical_link3: bool,
) -> Result<Theta, ScenarioError> {
    let theta0 = nominal.dynamics.theta();
    Ok(match rho_spec {
        RhoSpec::Exact { factor } => {
            non_negative(&format!("{key}.factor"), factor)?;
            (theta0 - truth.dynamics.theta()).abs() * factor
        }
        RhoSpec::Box {
            mass_scale,
            payload_kg,
        } => {
            non_negative(&format!("{key}.mass_scale"), mass_scale)?;
            non_negative(&format!("{key}.payload_kg"), payload_kg)?;
            let mut rho = theta0.abs() * mass_scale;
            // Armature and viscous friction are not uncertain in this box.
            for j in 0..NJ {
                rho[12 * j + 10] = 0.0;
                rho[12 * j + 11] = 0.0;
            }
            let with_payload = nominal
                .perturbed(&Perturbation {
                    payload_kg,
                    ..Perturbation::default()
                })
                .map_err(|e| err(format!("{key}.payload_kg"), e.to_string()))?;
            rho += (with_payload.dynamics.theta() - theta0).abs();
            if physical_link3 {
                let fixed = nominal
                    .perturbed(&Perturbation {
                        physical_link3: true,
                        ..Perturbation::default()
                    })
                    .map_err(|e| err("plant.truth.physical_link3", e.to_string()))?;
                rho += (fixed.dynamics.theta() - theta0).abs();
            }
            rho
        }
    })
}

fn probability(key: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(err(
            key,
            format!("must be a probability in [0, 1), got {v}"),
        ))
    }
}

fn finite3(key: &str, v: &[f64; 3]) -> Result<(), ScenarioError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(err(format!("{key}[{i}]"), "must be finite"));
        }
    }
    Ok(())
}

fn pose_finite(key: &str, pose: &PoseSpec) -> Result<(), ScenarioError> {
    finite3(&format!("{key}.position_m"), &pose.position_m)?;
    finite3(&format!("{key}.rpy_deg"), &pose.rpy_deg)
}

fn all_visible(
    key: &str,
    intr: &Intrinsics,
    g_co: &RigidMotion,
    target: &Target,
) -> Result<(), ScenarioError> {
    let f = camera::project(intr, g_co, target);
    for i in 0..target.len() {
        if !f.is_valid(i) {
            let what = if key == "goal" {
                "at the goal pose"
            } else {
                "at the start"
            };
            return Err(err(
                key,
                format!(
                    "target point {i} is not visible {what} ({:?})",
                    f.visibility[i]
                ),
            ));
        }
    }
    Ok(())
}
