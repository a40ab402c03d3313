//! How each process of the run is started (again, for a restart).

use super::error::{LinkWait, SupervisorError};
use super::policy::Role;
use super::table::{Processes, SlotId, Start};
use runtime::clock;
use runtime::clock::Strategy;
use runtime::contract::services;
use runtime::driver as rt;
use runtime::driver::Mode;
use runtime::ipc::IpcError;
use runtime::ipc::RunId;
use runtime::link_args::LinkArgs;
use std::ffi::OsString;
use std::path::PathBuf;
use std::time::Duration;

/// How to start each process of the run on this host (again, for a restart).
pub struct Launch {
    pub binaries: Vec<PathBuf>,
    pub scenario: PathBuf,
    pub run_id: String,
    pub out: PathBuf,
    pub mode: Mode,
    pub strategy: Strategy,
    pub priority: u8,
    pub cpus: Vec<usize>,
}

impl Launch {
    /// The command line of a role's process.
    pub fn start(&self, role: Role) -> Start {
        let i = role.index();
        let mut args: Vec<OsString> = vec![
            "--scenario".into(),
            self.scenario.clone().into(),
            "--run-id".into(),
            self.run_id.clone().into(),
            "--run-dir".into(),
            self.out.clone().into(),
            "--mode".into(),
            self.mode.to_string().into(),
            "--strategy".into(),
            self.strategy.to_string().into(),
        ];
        if self.mode == Mode::Realtime && self.priority > 0 {
            args.push("--priority".into());
            args.push(
                runtime::placement::priority_of(role, self.priority)
                    .to_string()
                    .into(),
            );
        }
        if let Some(c) = self.cpus.get(i) {
            args.push("--cpu".into());
            args.push(c.to_string().into());
        }
        Start {
            program: self.binaries[i].clone(),
            args,
            rejoins: true,
            own_group: false,
        }
    }
}

/// The command line of a link (it is not told it rejoins: a new link simply links).
pub fn link_start(program: PathBuf, args: &LinkArgs) -> Start {
    Start {
        program,
        args: args.to_args().into_iter().map(OsString::from).collect(),
        rejoins: false,
        own_group: false,
    }
}

/// Waits until the link in `slot` has made the run's joint-state topic (it makes every topic
/// it carries before it links); an error if the link exits first or takes 20 s.
pub(super) fn wait_for_topics(
    run: &RunId,
    table: &mut Processes,
    slot: SlotId,
) -> Result<(), SupervisorError> {
    wait_until_made(
        run,
        table,
        slot,
        services::JOINT_STATE,
        "made the run's topics",
    )
}

/// Waits until the link in `slot` has made the run's publish-subscribe service `service`
/// (`done` says what that means, for the errors): an error if it exits first or takes 20 s.
pub(super) fn wait_until_made(
    run: &RunId,
    table: &mut Processes,
    slot: SlotId,
    service: &str,
    done: &'static str,
) -> Result<(), SupervisorError> {
    use iceoryx2::prelude::*;
    let cfg = run.config()?;
    let name = ServiceName::new(service)
        .map_err(|e| IpcError::caused(format!("the service name {service}"), e))?;
    let ended = |why| SupervisorError::Link {
        flag: None,
        done,
        why,
    };
    let until = clock::now_ns() + 20_000_000_000;
    loop {
        if ipc::Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe)
            .unwrap_or(false)
        {
            return Ok(());
        }
        if let Some(code) = table.code(slot) {
            return Err(ended(LinkWait::Exited(code)));
        }
        if rt::stop_requested() {
            return Err(ended(LinkWait::Interrupted));
        }
        if clock::now_ns() > until {
            return Err(ended(LinkWait::TimedOut { within_s: 20 }));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
