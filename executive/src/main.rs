//! `executive`: validates a scenario, launches the plant, observer and controller as
//! separate processes on the run's own iceoryx2 identity, supervises them, records every
//! topic, stops them in order and writes the run report.

mod cli;

use clap::{Parser, Subcommand};
use executive::supervisor::error::SupervisorError;
use executive::supervisor::locks::clean;
use executive::supervisor::run::run;
use executive::supervisor::say;
use runtime::contract::Role;
use runtime::driver as rt;
use runtime::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "executive",
    about = "Run the visual feedback process set and report on its deadlines"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Validate a scenario and print what will run.
    Check {
        scenario: PathBuf,
        /// The placement to check: `observer` on another host (the plant and the
        /// controller cannot be split)
        #[arg(long, value_parser = runtime::placement::parse_remote)]
        remote: Option<Role>,
        /// Write the target's points in the image at the start and at the goal (SVG) here
        #[arg(long, value_name = "FILE")]
        views: Option<PathBuf>,
    },
    /// Remove what a run left in iceoryx2's directories (after a crash, or after processes
    /// started by hand, e.g. by scripts/launch.sh). Refuses while a process of the run lives.
    Clean {
        #[arg(long)]
        run_id: String,
    },
    /// Launch, supervise and report a run.
    Run(cli::RunCmd),
    /// Print the sample contract (every sample's fields with type, offset, size and
    /// meaning; the codes and flags), generated from the Rust types.
    Contract {
        #[arg(long, default_value = "md", value_parser = ["md", "json"])]
        format: String,
    },
    /// Print the scenario file's reference (every key with its type, default and meaning, a
    /// table per section: md) or its JSON Schema (json), generated from the Rust types that
    /// read the file.
    Schema {
        #[arg(long, default_value = "md", value_parser = ["md", "json"])]
        format: String,
    },
    /// Run one process of a run whose plant and controller are on another host (there:
    /// `executive run --remote observer`), with this host's end of the Zenoh link.
    Agent(cli::AgentCmd),
    /// Receive read-only copies of a run on a monitoring host (the robot host runs
    /// `executive run --monitor-listen`): every topic appears in this host's iceoryx2 under
    /// the run's id until the run ends; nothing published here reaches the run.
    Watch(cli::WatchCmd),
    /// Drive an observer and a controller with a recorded run's joint states and camera
    /// frames (lockstep) and compare their estimates and torques with the recorded ones.
    Replay(cli::ReplayCmd),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The run folder, the run log and iceoryx2's files are owner-only from the start.
    runtime::owned::owner_only_umask();
    match cli.command {
        Cmd::Check {
            scenario,
            remote,
            views,
        } => check(&scenario, remote, views.as_deref()),
        Cmd::Clean { run_id } => match clean(&run_id) {
            Ok(n) => {
                say(&format!("removed {n} files of run {run_id}\n"));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive clean: {e}");
                ExitCode::from(runtime::exit::ERROR)
            }
        },
        Cmd::Contract { format } => {
            // `say`: a closed stdout (`| head`) ends the output, not in a panic.
            match format.as_str() {
                "json" => say(&format!("{:#}\n", runtime::contract::spec::json())),
                _ => say(&runtime::contract::spec::markdown()),
            }
            ExitCode::SUCCESS
        }
        Cmd::Schema { format } => {
            match format.as_str() {
                "json" => say(&format!(
                    "{:#}\n",
                    runtime::scenario::reference::json_schema()
                )),
                _ => say(&runtime::scenario::reference::markdown()),
            }
            ExitCode::SUCCESS
        }
        Cmd::Replay(c) => {
            rt::install_signal_handlers();
            replay(&c.plan())
        }
        Cmd::Agent(c) => {
            rt::install_signal_handlers();
            agent(&c.plan())
        }
        Cmd::Watch(c) => {
            rt::install_signal_handlers();
            watch(&c.plan())
        }
        Cmd::Run(c) => {
            rt::install_signal_handlers();
            match run(&c.plan()) {
                Ok(true) => ExitCode::SUCCESS,
                Ok(false) => ExitCode::from(runtime::exit::FAILED),
                Err(e) => {
                    eprintln!("executive run: {e}");
                    ExitCode::from(e.exit_code())
                }
            }
        }
    }
}

/// `executive check`: the scenario in words, and the placement if one is given; exit 2 with
/// the error if the scenario is refused.
fn check(scenario: &Path, remote: Option<Role>, views: Option<&Path>) -> ExitCode {
    match Scenario::load(scenario) {
        Ok(s) => {
            say(&executive::check::describe(&s));
            if let Some(r) = remote {
                say(&runtime::placement::describe(&s, r));
            }
            if let Some(file) = views {
                if let Err(e) =
                    runtime::owned::write_whole(file, executive::check::views_svg(&s).as_bytes())
                {
                    eprintln!("executive check: --views {}: {e}", file.display());
                    return ExitCode::from(runtime::exit::WRITE_FAILED);
                }
                say(&format!("views written to {}\n", file.display()));
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("executive check: {}: {e}", scenario.display());
            ExitCode::from(runtime::exit::ERROR)
        }
    }
}

/// `executive replay`: exit 0 when every estimate and torque came out bit for bit, 1 at a
/// divergence, 2 when the replay could not run.
fn replay(opts: &executive::replay::ReplayPlan) -> ExitCode {
    match executive::replay::replay(opts) {
        Ok(o) => {
            say(&executive::replay::describe(&opts.run_dir, &o));
            if o.comparison.first.is_none() {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(runtime::exit::FAILED)
            }
        }
        Err(e) => {
            eprintln!("executive replay: {e}");
            ExitCode::from(runtime::exit::ERROR)
        }
    }
}

fn agent(opts: &executive::supervisor::agent::AgentPlan) -> ExitCode {
    let outcome = executive::supervisor::agent::agent(opts).map(|o| {
        let head = format!(
            "executive agent: run {}: {} exit {}, link exit {}, {} restarts\n",
            opts.run_id.as_str(),
            opts.role.name(),
            o.process_exit.map_or("none".into(), |c| c.to_string()),
            o.link_exit.map_or("none".into(), |c| c.to_string()),
            o.restarts
        );
        let ok = o.ok();
        (head, o.notes, o.link, ok)
    });
    remote_end("executive agent", outcome)
}

fn watch(opts: &executive::supervisor::watch::WatchPlan) -> ExitCode {
    let outcome = executive::supervisor::watch::watch(opts).map(|o| {
        let head = format!(
            "executive watch: run {}: link exit {}\n",
            opts.run_id.as_str(),
            o.link_exit.map_or("none".into(), |c| c.to_string())
        );
        let per_topic = o
            .received
            .iter()
            .map(|(topic, n)| format!("  {topic}: {n} samples\n"))
            .collect::<String>();
        let ok = o.ok();
        (head, o.notes, per_topic, ok)
    });
    remote_end("executive watch", outcome)
}

/// How `executive agent` and `executive watch` end: their account (a head line, the notes,
/// then `tail`) on stderr and exit 0 if all went well, 1 if not; 2 with the error if they
/// could not start.
fn remote_end(
    what: &str,
    outcome: Result<(String, Vec<String>, String, bool), SupervisorError>,
) -> ExitCode {
    match outcome {
        Ok((head, notes, tail, ok)) => {
            let mut t = head;
            for n in &notes {
                t += &format!("  {n}\n");
            }
            t += &tail;
            eprint!("{t}");
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(runtime::exit::FAILED)
            }
        }
        Err(e) => {
            eprintln!("{what}: {e}");
            ExitCode::from(runtime::exit::ERROR)
        }
    }
}
