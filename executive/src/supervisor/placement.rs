//! Where the processes run: all on this host, or the observer on another host, reached
//! through a Zenoh link (`vfx-link`, one on each host). The plant and the controller always
//! share a host: the torque loop never crosses.

use super::launch::sibling;
use super::policy::Role;
use crate::contract::services;
use crate::scenario::{Scenario, VelocityInput};
use std::path::PathBuf;

/// `--remote`: the role that runs on another host; only the observer may.
pub fn parse_remote(s: &str) -> Result<Role, String> {
    match Role::from_name(s) {
        Some(Role::Observer) => Ok(Role::Observer),
        Some(_) => Err(format!(
            "`{s}`: the plant and the controller share a host (torque_command never crosses a \
             link); only the observer can run on another host"
        )),
        None => Err(format!(
            "`{s}`: not a process (only `observer` can run on another host)"
        )),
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
    pub fn check(&self, remote: Option<Role>) -> Result<(), String> {
        let given = !self.listen.is_empty() || !self.connect.is_empty();
        match (remote, given) {
            (Some(r), false) => Err(format!(
                "--remote {}: give --link-listen or --link-connect (where the other host's link is)",
                r.name()
            )),
            (None, true) => Err("--link-listen and --link-connect need --remote".into()),
            _ => Ok(()),
        }
    }
}

/// The topics that go from the robot's host (plant, controller) to the vision host
/// (observer): the joint state every tick, the camera's frames, the run's commands, and the
/// controller's telemetry when the observer is fed the commanded velocity.
pub fn to_vision_host(s: &Scenario) -> Vec<&'static str> {
    let mut t = vec![
        services::JOINT_STATE,
        services::CAMERA_FRAME,
        services::RUN_CONTROL,
    ];
    if s.spec.observer.velocity_input == VelocityInput::Commanded {
        t.push(services::CONTROLLER_TELEMETRY);
    }
    t
}

/// The topics that come back: the estimate and the observer's status (its heartbeat).
pub fn to_robot_host() -> Vec<&'static str> {
    vec![services::POSE_ESTIMATE, services::NODE_STATUS]
}

/// What `executive check --remote` prints: who runs where and what crosses.
pub fn describe(s: &Scenario, remote: Role) -> String {
    let names = |v: Vec<&'static str>| v.join(", ");
    format!(
        "  placement: plant and controller here, the {} on another host; to it: {}; back: {}; \
         torque_command stays here\n",
        remote.name(),
        names(to_vision_host(s)),
        names(to_robot_host())
    )
}

/// The grace after the final state before a link exits (the last estimate and the remote
/// process's DONE still cross).
pub const LINK_GRACE_S: f64 = 1.0;

/// How long a link waits for the other host's link, once heard, before it exits with
/// [`LINK_SILENT`] (the links beat every 100 ms).
pub const LINK_SILENCE_S: f64 = 3.0;

/// `vfx-link`'s exit code when the other host's link went silent.
pub const LINK_SILENT: i32 = 3;

/// The command line of this host's `vfx-link` for run `run_id`: `robot` is the host of the
/// plant and the controller, the other the vision host; the link writes link.json to `out`.
pub fn link_command(
    s: &Scenario,
    run_id: &str,
    robot: bool,
    ends: &Endpoints,
    out: &std::path::Path,
) -> Result<(PathBuf, Vec<String>), String> {
    let short = |v: Vec<&'static str>| {
        v.iter()
            .map(|n| n.trim_start_matches("vfx/"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let (sent, inn) = if robot {
        (to_vision_host(s), to_robot_host())
    } else {
        (to_robot_host(), to_vision_host(s))
    };
    let mut args = vec![
        "--run-id".to_string(),
        run_id.to_string(),
        "--inbound".into(),
        short(inn),
        "--outbound".into(),
        short(sent),
        "--until-final".into(),
        LINK_GRACE_S.to_string(),
        "--silence".into(),
        LINK_SILENCE_S.to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    for e in &ends.listen {
        args.extend(["--listen".to_string(), e.clone()]);
    }
    for e in &ends.connect {
        args.extend(["--connect".to_string(), e.clone()]);
    }
    Ok((sibling("vfx-link")?, args))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_observer_may_run_elsewhere() {
        assert_eq!(parse_remote("observer"), Ok(Role::Observer));
        for r in ["plant", "controller"] {
            let e = parse_remote(r).unwrap_err();
            assert!(e.contains("torque_command never crosses"), "{e}");
        }
        assert!(
            parse_remote("camera")
                .unwrap_err()
                .contains("not a process")
        );
        let none = Endpoints::default();
        assert!(
            none.check(Some(Role::Observer))
                .unwrap_err()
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
