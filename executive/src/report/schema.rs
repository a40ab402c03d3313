//! The run report's shape (report.json) as serde types: what `bench sim` and `executive run`
//! both write ([`RunReport`]), and what only the supervised run adds ([`SupervisedReport`]).
//! The report is built from these types and read back into them.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The largest and the root-mean-square value of an error over a window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorStat {
    pub max: f64,
    pub rms: f64,
}

/// The errors over the last quarter of the run: the ultimate error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ultimate {
    pub window: String,
    pub position_error_m: ErrorStat,
    pub rotation_error_rad: ErrorStat,
    pub estimation_position_error_m: ErrorStat,
    pub estimation_rotation_error_rad: ErrorStat,
}

/// The errors at the last tick (none if no tick ran).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FinalErrors {
    pub position_error_m: Option<f64>,
    pub rotation_error_rad: Option<f64>,
    pub estimation_position_error_m: Option<f64>,
    pub estimation_rotation_error_rad: Option<f64>,
    pub norm_x: Option<f64>,
    pub w: Option<f64>,
}

/// The frames the observer took and refused, and those the camera dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraCounts {
    pub accepted: u64,
    pub rejected: u64,
    pub dropped: u64,
}

/// The scenario's convergence targets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConvergenceTargets {
    pub position_m: f64,
    pub rotation_deg: f64,
}

/// Theorem 1's check: ‖x‖ against the radius ω of its ultimate bound.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UubCheck {
    pub omega: f64,
    pub lambda_min_q: f64,
    pub sum_eps_rho: Option<f64>,
    pub norm_x_max_after_settle: f64,
    pub window: String,
    /// When ‖x‖ last left the ball (none: it never settled inside).
    pub settle_time_s: Option<f64>,
    /// ‖x‖ ≤ ω over the window, and finite on every tick of the run.
    pub held: bool,
    /// Ticks whose ‖x‖ is not finite (the run diverged), and when the first came.
    #[serde(default)]
    pub nonfinite_ticks: u64,
    #[serde(default)]
    pub first_nonfinite_s: Option<f64>,
    pub ratio_to_omega: f64,
    pub ticks_outside_ball: u64,
    pub w_not_decreasing_outside_ball: u64,
    pub norm_x_initial: Option<f64>,
}

/// The free camera's passivity (eq. 29): ∫ uᵀν dt against ΔV.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassivityCheck {
    pub v_initial: f64,
    pub v_final: f64,
    pub delta_v: f64,
    pub integral_u_nu: f64,
    pub max_abs_residual: f64,
}

/// One parameter group (over every joint) against the bounds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroupBound {
    pub group: String,
    pub components: u32,
    /// Components with |θ_i − θ0_i| > ρ_i.
    pub outside: u32,
    /// The largest |θ_i − θ0_i| − ρ_i in the group: positive, by how much ρ is too small;
    /// zero or negative (a group inside its bound), the tightest margin.
    pub worst_excess: f64,
    /// Where it is ("joint 6 m").
    pub worst_at: String,
    /// ‖θ0 − θ‖ over the group, and ‖θ̂ − θ‖ for the controller's last θ̂ (when it reported
    /// one).
    pub distance_initial: f64,
    pub distance_final: Option<f64>,
}

/// The parameters against the bounds the controller was given (the plant's true θ is known).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParameterCheck {
    /// The robust law's assumption (eq. 35), |θ − θ0| ≤ ρ in every component.
    pub within_rho: bool,
    pub adaptation: bool,
    /// With adaptation: θ in the projection box (the update's guarantee needs it).
    pub within_projection: Option<bool>,
    pub groups: Vec<GroupBound>,
}

/// What every run report holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    pub scenario: String,
    pub mode: String,
    pub duration_s: f64,
    pub ticks: u64,
    pub camera_frames: u64,
    pub camera: CameraCounts,
    #[serde(rename = "final")]
    pub final_errors: FinalErrors,
    pub ultimate: Ultimate,
    pub converged: bool,
    pub convergence: ConvergenceTargets,
    /// None for the free camera (no Theorem 1) or a run without ticks.
    pub uub: Option<UubCheck>,
    /// The free camera only.
    pub passivity: Option<PassivityCheck>,
    /// The Puma only.
    pub parameters: Option<ParameterCheck>,
    pub controller_hold_ticks: u64,
    /// The first tick at which the plant's integration failed or its state was not finite
    /// (absent when neither happened, and in reports from before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_failure: Option<StateFailure>,
    /// Losses of vision, re-initialisations and joint limits (absent in reports from before).
    #[serde(default)]
    pub vision: VisionReport,
    /// Per deadline path (`runtime::summary::PathSummary`).
    pub deadlines: Value,
    pub safe_stop: bool,
    pub faults: Vec<String>,
    pub processes: Value,
    pub wall_time_s: f64,
    pub sim_to_wall_ratio: Option<f64>,
}

/// Where a run's state first failed: the tick, what failed, and the joint that ran away.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateFailure {
    pub tick: u64,
    pub time_s: f64,
    /// `integration failed` (the plant's flag: it could not integrate the tick and held its
    /// state) or `non-finite state`.
    pub what: String,
    /// The joint (from 1) with a non-finite value, or else the largest joint velocity.
    pub joint: usize,
    pub q_rad: f64,
    pub qd_rad_s: f64,
}

/// Torque misses and plant overruns against the miss budget.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeadlineBudget {
    pub torque_misses: u64,
    pub counted_from: String,
    pub miss_budget: u64,
    pub plant_overruns: u64,
}

/// What `executive run` adds: the run log's account, the fault windows, the processes' own
/// summaries, the restart policy's doing and the verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SupervisedReport {
    #[serde(flatten)]
    pub run: RunReport,
    /// Per topic: published, recorded, lost (and the log's files).
    pub recording: Value,
    pub fault_windows: Value,
    pub safe_stop_entered: bool,
    pub restarts: u64,
    pub on_failure: String,
    /// Each process's own account (`runtime::summary::Figures`), null if it left none.
    pub nodes: Value,
    pub strategy: String,
    pub leftover_iceoryx2_files: Vec<String>,
    /// With a process on another host: this host's link's account (`runtime::summary::LinkSummary`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<Value>,
    /// With `--monitor-listen`: the read-only link to monitoring hosts (its endpoints, exit,
    /// whether it ended during the run, and its account).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monitor_link: Option<Value>,
    /// With a process on another host: how often its agent started it again there (seen
    /// here by the new pid in its status; `restarts` counts this host's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remote_restarts: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadlines_note: Option<String>,
    pub deadlines_budget: DeadlineBudget,
    pub passed: bool,
    pub output_error: Option<String>,
    /// The run's figures at its end (`report::figures::RunFigures`, as `--metrics` serves
    /// them during the run): key → value, null where not known.
    pub figures: Value,
}

/// One loss of vision or re-initialisation of the estimate (times from the start of the run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisionEpisode {
    /// "loss" (no frame accepted for `vision.lost_after_s`) or "re-initialisation" (the
    /// estimate was set from a frame's points while frames kept coming).
    pub kind: String,
    /// The capture time of the last frame accepted before it.
    pub last_frame_s: f64,
    /// When the observer declared vision lost.
    pub lost_s: Option<f64>,
    /// When a frame was accepted again.
    pub back_s: Option<f64>,
    /// When the estimate had settled (`vision.settle_frames` accepted in a row) and the
    /// controller tracked again; none if the run ended first.
    pub settled_s: Option<f64>,
    /// From the last frame to the first frame back (to the run's end if none came back).
    pub length_s: Option<f64>,
    /// Time the controller held its posture for vision lost or settling.
    pub vision_hold_s: f64,
    pub reinitialised: bool,
    /// When the plant entered its safe stop during it.
    pub safe_stop_s: Option<f64>,
    /// The true pose error on the tick before it began, and the largest during it.
    pub position_error_at_start_m: f64,
    pub max_position_error_m: f64,
}

/// Joint-limit events: the controller's holds at the margin and ticks the plant flagged a
/// joint outside its limits.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointLimitAccount {
    pub limit_holds: u64,
    pub limit_hold_ticks: u64,
    pub first_limit_hold_s: Option<f64>,
    pub joint_limit_ticks: u64,
    pub first_joint_limit_s: Option<f64>,
}

/// Vision losses, re-initialisations and joint limits over a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VisionReport {
    pub losses: u64,
    pub reinitialisations: u32,
    pub vision_hold_ticks: u64,
    /// In order, at most `report::vision::MAX_EPISODES`.
    pub episodes: Vec<VisionEpisode>,
    pub episodes_not_listed: u64,
    pub joint_limits: JointLimitAccount,
}
