//! Where the processes run: all on this host, or the observer on another host, reached
//! through a Zenoh link (`vfx-link`, one on each host). The plant and the controller always
//! share a host: the torque loop never crosses.

use crate::contract::{Role, services};
use crate::link_args::LinkArgs;
use crate::scenario::{Scenario, VelocityInput};
use std::path::PathBuf;

/// The path of the binary `name` next to the running one (the workspace builds them side by side).
pub fn sibling(name: &str) -> Result<PathBuf, PlacementError> {
    let exe = std::env::current_exe().map_err(PlacementError::OwnPath)?;
    let p = exe.with_file_name(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(PlacementError::NoBinary(p))
    }
}

/// The SCHED_FIFO priority of a role's process for a run at `priority`: in data-flow order,
/// the plant, then the observer (whose estimate the controller waits for), then the
/// controller, one step each, never below 1.
pub fn priority_of(role: Role, priority: u8) -> u8 {
    let below = role.index() as u8;
    priority.saturating_sub(below).max(1)
}

/// Why a placement, or the binaries it needs, is refused.
#[derive(Debug)]
pub enum PlacementError {
    /// The running binary's own path is unknown.
    OwnPath(std::io::Error),
    /// A binary of the set is not next to the running one.
    NoBinary(PathBuf),
    /// `--remote` names the plant or the controller.
    SplitsTheTorqueLoop(String),
    /// `--remote` names no process.
    NotAProcess(String),
    /// `--remote` without an endpoint of the link.
    NoEndpoint(Role),
    /// An endpoint without `--remote`.
    EndpointWithoutRemote,
}

impl std::fmt::Display for PlacementError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlacementError::OwnPath(e) => write!(f, "cannot find the executive's own path: {e}"),
            PlacementError::NoBinary(p) => write!(
                f,
                "{} not found next to the executive; build the workspace (cargo build --release)",
                p.display()
            ),
            PlacementError::SplitsTheTorqueLoop(s) => write!(
                f,
                "`{s}`: the plant and the controller share a host (torque_command never crosses a \
                 link); only the observer can run on another host"
            ),
            PlacementError::NotAProcess(s) => write!(
                f,
                "`{s}`: not a process (only `observer` can run on another host)"
            ),
            PlacementError::NoEndpoint(r) => write!(
                f,
                "--remote {}: give --link-listen or --link-connect (where the other host's link is)",
                r.name()
            ),
            PlacementError::EndpointWithoutRemote => {
                write!(f, "--link-listen and --link-connect need --remote")
            }
        }
    }
}

impl std::error::Error for PlacementError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            PlacementError::OwnPath(e) => Some(e),
            _ => None,
        }
    }
}

/// `--remote`: the role that runs on another host; only the observer may.
pub fn parse_remote(s: &str) -> Result<Role, PlacementError> {
    let echo = || s.chars().take(80).collect::<String>();
    match Role::from_name(s) {
        Some(Role::Observer) => Ok(Role::Observer),
        Some(_) => Err(PlacementError::SplitsTheTorqueLoop(echo())),
        None => Err(PlacementError::NotAProcess(echo())),
    }
}

/// The Zenoh endpoints of this host's link.
#[derive(Clone, Debug, Default)]
pub struct Endpoints {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
}

impl Endpoints {
    /// Refuses endpoints without a role to carry, and a role without endpoints.
    pub fn check(&self, remote: Option<Role>) -> Result<(), PlacementError> {
        let given = !self.listen.is_empty() || !self.connect.is_empty();
        match (remote, given) {
            (Some(r), false) => Err(PlacementError::NoEndpoint(r)),
            (None, true) => Err(PlacementError::EndpointWithoutRemote),
            _ => Ok(()),
        }
    }
}

/// The topics that go from the robot's host (plant, controller) to the vision host
/// (observer): the joint state every tick, the camera's frames, the run's commands, and the
/// controller's telemetry when the observer is fed the commanded velocity.
pub fn to_vision_host(scenario: &Scenario) -> Vec<&'static str> {
    let mut t = vec![
        services::JOINT_STATE,
        services::CAMERA_FRAME,
        services::RUN_CONTROL,
    ];
    if scenario.spec.observer.velocity_input == VelocityInput::Commanded {
        t.push(services::CONTROLLER_TELEMETRY);
    }
    t
}

/// The topics that come back: the estimate and the observer's status (its heartbeat).
pub fn to_robot_host() -> Vec<&'static str> {
    vec![services::POSE_ESTIMATE, services::NODE_STATUS]
}

/// What a monitoring host gets copies of: every topic of the run but the executive's
/// back-pressure to the plant (`recorded`), torque_command included. They go out through a
/// read-only link: nothing the monitoring host publishes comes back.
pub fn to_monitoring_host() -> Vec<&'static str> {
    vec![
        services::JOINT_STATE,
        services::CAMERA_FRAME,
        services::POSE_ESTIMATE,
        services::TORQUE_COMMAND,
        services::CONTROLLER_TELEMETRY,
        services::GROUND_TRUTH,
        services::RUN_CONTROL,
        services::NODE_STATUS,
    ]
}

/// The beat a read-only link publishes (`vfx-link --read-only`) and a monitoring host's link
/// hears; made once the read-only link's Zenoh session is up, so its existence says the
/// link is listening.
pub const READ_ONLY_BEAT: &str = "vfx/link_beat/read_only";

/// What `executive check --remote` prints: who runs where and what crosses.
pub fn describe(scenario: &Scenario, remote: Role) -> String {
    let names = |v: Vec<&'static str>| v.join(", ");
    format!(
        "  placement: plant and controller here, the {} on another host; to it: {}; back: {}; \
         torque_command stays here\n",
        remote.name(),
        names(to_vision_host(scenario)),
        names(to_robot_host())
    )
}

/// The grace after the final state before a link exits (the last estimate and the remote
/// process's DONE still cross).
pub const LINK_GRACE_S: f64 = 1.0;

/// How often the two hosts' links beat to each other (and look for new services), ms.
pub const LINK_BEAT_EVERY_MS: u64 = 100;

/// The longest a link's wake-up relay waits at a time before it looks at the local
/// subscribers again (a wake-up whose data came before it is found then), ms.
pub const LINK_WAKE_RECHECK_MS: u64 = 5;

/// How long a link waits for the other host's link, once heard, before it exits with
/// [`LINK_SILENT`] (the links beat every [`LINK_BEAT_EVERY_MS`]).
pub const LINK_SILENCE_S: f64 = 3.0;

/// `vfx-link`'s exit code when the other host's link went silent.
pub const LINK_SILENT: u8 = 3;

/// The command line of this host's `vfx-link` for run `run_id`: `robot` is the host of the
/// plant and the controller, the other the vision host; the link writes link.json to `out`.
pub fn link_command(
    scenario: &Scenario,
    run_id: &str,
    robot: bool,
    ends: &Endpoints,
    out: &std::path::Path,
) -> Result<(PathBuf, LinkArgs), PlacementError> {
    let (sent, inn) = if robot {
        (to_vision_host(scenario), to_robot_host())
    } else {
        (to_robot_host(), to_vision_host(scenario))
    };
    let args = LinkArgs {
        run_id: run_id.to_string(),
        inbound: short(&inn),
        outbound: short(&sent),
        listen: ends.listen.clone(),
        connect: ends.connect.clone(),
        until_final: Some(LINK_GRACE_S),
        silence: Some(LINK_SILENCE_S),
        out: Some(out.to_path_buf()),
        ..LinkArgs::default()
    };
    Ok((sibling("vfx-link")?, args))
}

/// The topics' short names, as vfx-link takes them.
fn short(v: &[&'static str]) -> Vec<String> {
    v.iter()
        .map(|n| n.trim_start_matches("vfx/").to_string())
        .collect()
}

/// The command line of the robot host's read-only link to monitoring hosts: it listens on
/// `listen`, sends [`to_monitoring_host`] and takes nothing in; link.json goes to `out`.
/// It runs until the executive stops it after the run.
pub fn read_only_link_command(
    run_id: &str,
    listen: &[String],
    out: &std::path::Path,
) -> Result<(PathBuf, LinkArgs), PlacementError> {
    let args = LinkArgs {
        run_id: run_id.to_string(),
        read_only: true,
        outbound: short(&to_monitoring_host()),
        out: Some(out.to_path_buf()),
        listen: listen.to_vec(),
        ..LinkArgs::default()
    };
    Ok((sibling("vfx-link")?, args))
}

/// The command line of a monitoring host's link (`executive watch`): it connects to the robot
/// host's read-only link at `connect`, takes [`to_monitoring_host`] in, ends [`LINK_GRACE_S`]
/// after the run's final state and exits [`LINK_SILENT`] when the robot host goes silent.
pub fn monitor_link_command(
    run_id: &str,
    connect: &[String],
    out: &std::path::Path,
) -> Result<(PathBuf, LinkArgs), PlacementError> {
    let args = LinkArgs {
        run_id: run_id.to_string(),
        monitor: true,
        inbound: short(&to_monitoring_host()),
        until_final: Some(LINK_GRACE_S),
        silence: Some(LINK_SILENCE_S),
        out: Some(out.to_path_buf()),
        connect: connect.to_vec(),
        ..LinkArgs::default()
    };
    Ok((sibling("vfx-link")?, args))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// modes.md: "the plant at `--priority`, the observer one less, the controller two less
    /// (never below 1)".
    #[test]
    fn priorities_step_down_in_data_flow_order_as_the_manual_says() {
        assert_eq!(priority_of(Role::Plant, 80), 80);
        assert_eq!(priority_of(Role::Observer, 80), 79);
        assert_eq!(priority_of(Role::Controller, 80), 78);
        assert_eq!(priority_of(Role::Controller, 2), 1);
        assert_eq!(priority_of(Role::Controller, 1), 1);
        assert_eq!(priority_of(Role::Observer, 1), 1);
        let page = include_str!("../../docs/modes.md");
        let flat = page.split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(
            flat.contains("the observer one less, the controller two less (never below 1)"),
            "modes.md no longer states the priorities"
        );
    }

    #[test]
    fn only_the_observer_may_run_elsewhere() {
        assert!(matches!(parse_remote("observer"), Ok(Role::Observer)));
        for r in ["plant", "controller"] {
            let e = parse_remote(r).unwrap_err();
            assert!(matches!(e, PlacementError::SplitsTheTorqueLoop(_)), "{e}");
            assert!(
                e.to_string().contains("torque_command never crosses"),
                "{e}"
            );
        }
        assert!(
            parse_remote("camera")
                .unwrap_err()
                .to_string()
                .contains("not a process")
        );
        let none = Endpoints::default();
        assert!(
            none.check(Some(Role::Observer))
                .unwrap_err()
                .to_string()
                .contains("--link-listen")
        );
        assert!(none.check(None).is_ok());
        let some = Endpoints {
            listen: vec!["tcp/0.0.0.0:7447".into()],
            connect: vec![],
        };
        assert!(some.check(None).is_err());
        assert!(some.check(Some(Role::Observer)).is_ok());
    }

    #[test]
    fn the_torque_command_never_crosses_and_the_two_hosts_mirror_each_other() {
        let s = Scenario::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/puma-eye-in-hand.toml"
        )))
        .unwrap();
        let all: Vec<_> = to_vision_host(&s)
            .into_iter()
            .chain(to_robot_host())
            .collect();
        assert!(!all.contains(&services::TORQUE_COMMAND));
        assert!(all.contains(&services::CAMERA_FRAME) && all.contains(&services::POSE_ESTIMATE));
        // Measured velocity: no telemetry goes over.
        assert!(!all.contains(&services::CONTROLLER_TELEMETRY));
    }
}
