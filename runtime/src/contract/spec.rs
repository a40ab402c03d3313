//! The contract as data, from the Rust types themselves: every sample's type name, size and
//! fields (type, offset, size, meaning and units), the wire codes and the flags. Printed by
//! `executive contract --format md|json`; the README's table is that output (a test checks).

use super::*;
use core::any::type_name_of_val;
use core::mem::{offset_of, size_of, size_of_val};
use iceoryx2::prelude::ZeroCopySend;

/// One field of a sample.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FieldSpec {
    pub name: &'static str,
    /// The Rust type (`u64`, `[f64; 7]`): little-endian, C layout.
    pub ty: &'static str,
    pub offset: usize,
    pub size: usize,
    pub meaning: &'static str,
}

/// One sample type and its service.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SampleSpec {
    pub service: &'static str,
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub direction: &'static str,
    pub rate: &'static str,
    pub fields: Vec<FieldSpec>,
    /// How the topic's publish-subscribe and event services are created.
    pub limits: crate::ipc::ServiceLimits,
}

macro_rules! sample {
    ($t:ty, $service:expr, $dir:literal, $rate:literal, { $($f:ident : $m:expr),* $(,)? }) => {{
        let x = <$t>::default();
        SampleSpec {
            service: $service,
            // SAFETY: the type name is a constant of the type, read and not written.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            size: size_of::<$t>(),
            align: core::mem::align_of::<$t>(),
            direction: $dir,
            rate: $rate,
            limits: crate::ipc::limits($service, crate::ipc::RECORDER_BUFFER),
            fields: vec![$(FieldSpec {
                name: stringify!($f),
                ty: type_name_of_val(&x.$f),
                offset: offset_of!($t, $f),
                size: size_of_val(&x.$f),
                meaning: $m,
            }),*],
        }
    }};
}

const SEQ: &str = "sequence number (per sample type, see the service)";
const PUBLISH: &str = "CLOCK_MONOTONIC time of publication (ns)";
const SAMPLE: &str = "this publisher's own sample number from 0 (gaps are losses; a restarted publisher starts again)";

/// Every sample of the contract, in data-flow order.
pub fn samples() -> Vec<SampleSpec> {
    vec![
        sample!(JointState, services::JOINT_STATE, "plant → all", "every tick", {
            seq: "tick k",
            publish_ns: "CLOCK_MONOTONIC time of publication (ns)",
            t_ns: "t_k = k h (ns since tick 0)",
            q: "joint angles (rad), the first n the arm's, the rest 0",
            qd: "joint rates (rad/s), the first n",
            applied: "torque applied over the last period (N m), the first n; free camera: its body velocity [v; ω] (m/s, rad/s)",
            flags: "JointState flags (below)",
            n: "the arm's number of joints (6 for the free camera)",
            sample: SAMPLE,
        }),
        sample!(CameraFrame, services::CAMERA_FRAME, "plant → observer", "camera rate", {
            seq: "frame number (gaps: dropouts)",
            publish_ns: PUBLISH,
            capture_tick: "the tick the image was taken at",
            capture_ns: "CLOCK_MONOTONIC time of capture (ns)",
            n: "number of target points (the first n entries are meaningful)",
            _reserved: "0",
            visibility: "per point: 0 visible, 1 behind the camera, 2 outside the image, 3 dropped",
            features: "pixel coordinates (u, v) per point (px)",
            sample: SAMPLE,
        }),
        sample!(PoseEstimate, services::POSE_ESTIMATE, "observer → controller", "every tick", {
            seq: "the tick k the estimate is for",
            publish_ns: PUBLISH,
            p: "p̄: the target in the camera frame (m)",
            r: "R̄, row-major",
            u_e: "u_e = K_e y, held since the last accepted frame",
            frame_seq: "the last accepted frame's seq, −1 before the first (signed)",
            frame_capture_ns: "its capture time (ns), 0 before the first",
            frames_accepted: "frames accepted so far",
            frames_rejected: "frames rejected so far",
            vision_age_ns: "the estimate's age: since the capture of the last accepted frame (ns, in plant ticks; since tick 0 before the first)",
            vision: "VisionState code (below)",
            reinitialisations: "re-initialisations of the estimate from a frame so far",
            sample: SAMPLE,
        }),
        sample!(TorqueCommand, services::TORQUE_COMMAND, "controller → plant", "every tick", {
            seq: "the tick k it answers",
            publish_ns: PUBLISH,
            tau: "joint torques (N m), the first n, the rest 0; free camera: body velocity [v; ω]",
            mode: "ControllerMode code (below)",
            n: "the joints it is for: must be JointState.n (else refused, safe stop)",
            sample: SAMPLE,
        }),
        sample!(ControllerTelemetry, services::CONTROLLER_TELEMETRY, "controller → recorder, observer", "every tick", {
            seq: "the tick k",
            publish_ns: PUBLISH,
            u_c: "u_c = K_c B(p_d) e_c, eq. (30) (m/s, rad/s)",
            e_c: "e_c on the estimate, eq. (18)",
            xi: "ξ = q̇ − q̇_r, eq. (36) (rad/s), the first n",
            qd_r: "q̇_r (rad/s), the first n",
            qdd_r: "q̈_r (rad/s²), the first n",
            u_s: "u_s of eq. (44), 12 per joint",
            theta_hat: "the parameters τ was computed with (θ0 or θ̂), 12 per joint",
            jacobian_condition: "condition number of J_b (1-norm)",
            latency_ns: "JointState k's publication to this sample (ns)",
            compute_ns: "the step's compute time (ns)",
            mode: "ControllerMode code",
            saturated: "1 if a torque was clipped to its limit",
            sample: SAMPLE,
        }),
        sample!(GroundTruth, services::GROUND_TRUTH, "plant → recorder", "every tick", {
            seq: "tick k",
            publish_ns: PUBLISH,
            p_co: "true target in the camera frame (m)",
            r_co: "its rotation, row-major",
            p_wc: "true camera in the world (m)",
            r_wc: "its rotation, row-major",
            sample: SAMPLE,
        }),
        sample!(RunControl, services::RUN_CONTROL, "executive (or a client) → all", "on demand, history 1", {
            seq: "command number from 1",
            publish_ns: PUBLISH,
            command: "Command code (below)",
            _reserved: "0",
            start_ns: "for START: CLOCK_MONOTONIC time of tick 0 (ns)",
        }),
        sample!(NodeStatus, services::NODE_STATUS, "all → executive", "at least every 100 ms", {
            seq: "status number from 1",
            publish_ns: PUBLISH,
            role: "Role code (below)",
            state: "NodeState code (below)",
            tick: "the last tick processed",
            misses: "the node's own deadline misses so far",
            pid: "process id",
            contract_version: "CONTRACT_VERSION (the executive refuses another)",
        }),
        sample!(Recorded, services::RECORDED, "executive → plant", "lockstep, ≤ every tick, history 1", {
            seq: SEQ,
            publish_ns: PUBLISH,
            tick: "the newest joint state the executive has recorded",
            sample: SAMPLE,
        }),
    ]
}

/// One wire code or flag bit: its identifier in generated clients, its value, its meaning.
pub struct Code {
    pub ident: String,
    pub code: u32,
    pub meaning: &'static str,
}

/// `SingularHold` → `SINGULAR_HOLD`.
fn upper_snake(ident: &str) -> String {
    let mut out = String::new();
    for (i, c) in ident.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.extend(c.to_uppercase());
    }
    out
}

macro_rules! codes_of {
    ($e:ty) => {
        <$e>::ALL
            .iter()
            .map(|c| Code {
                ident: upper_snake(c.ident()),
                code: c.code(),
                meaning: c.name(),
            })
            .collect::<Vec<_>>()
    };
}

/// (name, codes) of every wire code and of JointState's flags.
pub fn codes() -> Vec<(&'static str, Vec<Code>)> {
    let flag = |ident: &str, code: u32, meaning: &'static str| Code {
        ident: ident.to_string(),
        code,
        meaning,
    };
    vec![
        ("Command", codes_of!(Command)),
        ("Role", codes_of!(Role)),
        ("NodeState", codes_of!(NodeState)),
        ("ControllerMode", codes_of!(ControllerMode)),
        ("VisionState", codes_of!(VisionState)),
        (
            "JointState flags (bits)",
            vec![
                flag("SAFE_STOP", flags::SAFE_STOP, "safe stop"),
                flag(
                    "TORQUE_SATURATED",
                    flags::TORQUE_SATURATED,
                    "torque saturated",
                ),
                flag("JOINT_LIMIT", flags::JOINT_LIMIT, "joint limit"),
                flag("TORQUE_REJECTED", flags::TORQUE_REJECTED, "torque rejected"),
                flag("TORQUE_MISSED", flags::TORQUE_MISSED, "torque missed"),
                flag("FINAL", flags::FINAL, "final state"),
                flag(
                    "INTEGRATION_FAILED",
                    flags::INTEGRATION_FAILED,
                    "integration failed",
                ),
                flag("FRAME", flags::FRAME, "camera frame published before it"),
            ],
        ),
    ]
}

/// The contract as Markdown (docs/contract.md's section).
pub fn markdown() -> String {
    let mut m = format!(
        "Contract version {CONTRACT_VERSION}. Joint arrays hold {JOINTS} joints, θ-sized ones {PARAMETERS}; \
         C layout, little-endian, no padding (each sample's size is the sum of its fields).\n"
    );
    for s in samples() {
        let l = &s.limits;
        m += &format!(
            "\n**`{}`** — `{}`, {} B, {}, {}\n\nServices (publish-subscribe and event, both named `{}`): at most \
             {} publishers and {} subscribers, subscriber buffer up to {} samples, {} borrowed \
             samples, history {}, safe overflow {}; event ids up to {}, at most {} notifiers and {} \
             listeners.\n\n| field | type | offset | size | meaning |\n|---|---|---|---|---|\n",
            s.service,
            s.type_name,
            s.size,
            s.direction,
            s.rate,
            s.service,
            l.max_publishers,
            l.max_subscribers,
            l.subscriber_max_buffer_size,
            l.subscriber_max_borrowed_samples,
            l.history_size,
            if l.safe_overflow { "on" } else { "off" },
            l.event_id_max_value,
            l.max_notifiers,
            l.max_listeners,
        );
        for f in &s.fields {
            m += &format!(
                "| `{}` | `{}` | {} | {} | {} |\n",
                f.name, f.ty, f.offset, f.size, f.meaning
            );
        }
    }
    m += "\n| codes | values |\n|---|---|\n";
    for (name, values) in codes() {
        let v: Vec<String> = values
            .iter()
            .map(|c| format!("{} {}", c.code, c.meaning))
            .collect();
        m += &format!("| {name} | {} |\n", v.join(", "));
    }
    m
}

/// The contract as JSON: what a generated client needs (the Python package `python/` is
/// built from it).
pub fn json() -> serde_json::Value {
    let codes: serde_json::Map<String, serde_json::Value> = codes()
        .into_iter()
        .map(|(name, values)| {
            let v: Vec<serde_json::Value> = values
                .into_iter()
                .map(
                    |c| serde_json::json!({"ident": c.ident, "code": c.code, "meaning": c.meaning}),
                )
                .collect();
            (name.to_string(), v.into())
        })
        .collect();
    serde_json::json!({
        "contract_version": CONTRACT_VERSION,
        "joints": JOINTS,
        "parameters": PARAMETERS,
        "naming": {
            "prefix": "vfx<euid>_<run id>_",
            "root_path": "<base>/<run id>/",
            "base": format!("$XDG_RUNTIME_DIR/vfx if XDG_RUNTIME_DIR is absolute, a directory (not a symlink) of the effective user that group and others may not write, and <base> is at most {} bytes; else /tmp/vfx_<euid>", crate::ipc::BASE_DIR_MAX),
            "event_id": 0,
        },
        "samples": samples(),
        "codes": codes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every field is listed, in order, with no gap: the fields tile the sample.
    #[test]
    fn the_fields_of_every_sample_tile_it() {
        for s in samples() {
            let mut at = 0;
            for f in &s.fields {
                assert_eq!(f.offset, at, "{}.{}", s.type_name, f.name);
                at += f.size;
            }
            assert_eq!(at, s.size, "{}", s.type_name);
        }
        let joint_state = &samples()[0];
        assert_eq!(
            (joint_state.size, joint_state.fields[3].ty),
            (208, "[f64; 7]")
        );
    }
}
