//! `executive`: validates a scenario, launches the plant, observer and controller as
//! separate processes on the run's own iceoryx2 identity, supervises them, records every
//! topic, stops them in order and writes the run report.

use clap::{Parser, Subcommand};
use executive::report;
use executive::supervisor::disk::{DiskUse, mb};
use executive::supervisor::locks::clean;
use executive::supervisor::options::RunOpts;
use executive::supervisor::run::{RunError, run};
use executive::supervisor::say;
use runtime::driver as rt;
use runtime::scenario::{FaultKind, RhoSpec, Scenario};
use std::path::PathBuf;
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
        remote: Option<runtime::contract::Role>,
    },
    /// Remove what a run left in iceoryx2's directories (after a crash, or after processes
    /// started by hand, e.g. by scripts/launch.sh). Refuses while a process of the run lives.
    Clean {
        #[arg(long)]
        run_id: String,
    },
    /// Launch, supervise and report a run.
    Run(RunOpts),
    /// Print the sample contract (every sample's fields with type, offset, size and
    /// meaning; the codes and flags), generated from the Rust types.
    Contract {
        #[arg(long, default_value = "md", value_parser = ["md", "json"])]
        format: String,
    },
    /// Run one process of a run whose plant and controller are on another host (there:
    /// `executive run --remote observer`), with this host's end of the Zenoh link.
    Agent(executive::supervisor::agent::AgentOpts),
    /// Receive read-only copies of a run on a monitoring host (the robot host runs
    /// `executive run --monitor-listen`): every topic appears in this host's iceoryx2 under
    /// the run's id until the run ends; nothing published here reaches the run.
    Watch(executive::supervisor::watch::WatchOpts),
    /// Drive an observer and a controller with a recorded run's joint states and camera
    /// frames (lockstep) and compare their estimates and torques with the recorded ones.
    Replay(executive::replay::ReplayOpts),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The run folder, the run log and iceoryx2's files are owner-only from the start.
    runtime::owned::owner_only_umask();
    match cli.command {
        Cmd::Check { scenario, remote } => match Scenario::load(&scenario) {
            Ok(s) => {
                say(&describe(&s));
                if let Some(r) = remote {
                    say(&runtime::placement::describe(&s, r));
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive check: {}: {e}", scenario.display());
                ExitCode::from(2)
            }
        },
        Cmd::Clean { run_id } => match clean(&run_id) {
            Ok(n) => {
                say(&format!("removed {n} files of run {run_id}\n"));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("executive clean: {e}");
                ExitCode::from(2)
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
        Cmd::Replay(opts) => {
            rt::install_signal_handlers();
            match executive::replay::replay(&opts) {
                Ok(o) => {
                    let c = &o.comparison;
                    let mut t = format!(
                        "replay of {}: {} ticks compared, {} without a recorded answer\n",
                        opts.run_dir.display(),
                        c.ticks,
                        o.unrecorded
                    );
                    match &c.first {
                        None => t += "identical: every estimate and torque, bit for bit\n",
                        Some(d) => {
                            t += &format!(
                                "first divergence at tick {}: {} recorded {} replayed {}\n",
                                d.tick, d.field, d.recorded, d.replayed
                            );
                            for (f, x) in &c.largest {
                                t += &format!("  largest difference of {f}: {x:e}\n");
                            }
                        }
                    }
                    say(&t);
                    if c.first.is_none() {
                        ExitCode::SUCCESS
                    } else {
                        ExitCode::from(1)
                    }
                }
                Err(e) => {
                    eprintln!("executive replay: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Cmd::Agent(opts) => {
            rt::install_signal_handlers();
            let outcome = executive::supervisor::agent::agent(&opts).map(|o| {
                let head = format!(
                    "executive agent: run {}: {} exit {}, link exit {}, {} restarts\n",
                    opts.run_id,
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
        Cmd::Watch(opts) => {
            rt::install_signal_handlers();
            let outcome = executive::supervisor::watch::watch(&opts).map(|o| {
                let head = format!(
                    "executive watch: run {}: link exit {}\n",
                    opts.run_id,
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
        Cmd::Run(opts) => {
            rt::install_signal_handlers();
            match run(&opts) {
                Ok(true) => ExitCode::SUCCESS,
                Ok(false) => ExitCode::from(1),
                Err(RunError::Failed(e)) => {
                    eprintln!("executive run: {e}");
                    ExitCode::from(2)
                }
                Err(RunError::Write(e)) => {
                    eprintln!("executive run: output write failed: {e}");
                    ExitCode::from(74)
                }
            }
        }
    }
}

fn describe(s: &Scenario) -> String {
    let sp = &s.spec;
    let mut t = format!("scenario `{}`: {}\n", sp.name, sp.description);
    t += &format!(
        "  plant: {:?}, {} periods of {} us ({} s, states at ticks 0..={}), {} RK4 substep(s)\n",
        sp.plant.kind, s.ticks, sp.plant.period_us, sp.duration_s, s.ticks, sp.plant.substeps
    );
    if let Some(a) = &s.arm {
        let urdf = sp.plant.urdf.as_ref().map_or(String::new(), |u| {
            format!(
                " from {} ({} to {})",
                u.path.display(),
                u.base_link,
                u.tip_link
            )
        });
        t += &format!(
            "  robot: {}, {} joints{urdf}: {}\n",
            a.name,
            a.nominal.dof(),
            a.joint_names.join(", ")
        );
    }
    t += &format!(
        "  camera: {} Hz, latency {} s ({} ticks), noise {} px, {} points\n",
        sp.camera.rate_hz,
        sp.camera.latency_s,
        s.latency_ticks(),
        sp.camera.noise_px,
        s.target.len()
    );
    t += &format!(
        "  observer: velocity {:?}, K_e {:?}\n",
        sp.observer.velocity_input, sp.observer.k_e
    );
    t += &describe_controller(s);
    t += &format!(
        "  deadlines: torque {} us, vision {} us, estimate {} us; safe stop after {} misses, budget {}\n",
        sp.deadlines.torque_us,
        sp.deadlines.vision_us,
        sp.deadlines.estimate_us,
        sp.deadlines.safe_stop_after,
        sp.deadlines.miss_budget
    );
    let du = DiskUse::of(s);
    let out = &sp.output;
    t += &format!(
        "  output: run log about {} in all, in files of {} MiB, {}; trajectory.csv {} rows, about {}; at most {} on disk\n",
        mb(du.log_total),
        out.log_file_mb,
        if out.log_keep_files == 0 {
            "all kept".to_string()
        } else {
            format!(
                "the newest {} kept (at most {})",
                out.log_keep_files,
                mb(du.log_kept)
            )
        },
        report::trajectory_rows(s),
        mb(du.csv),
        mb(du.needed())
    );
    let sv = &sp.supervision;
    t += &format!(
        "  supervision: on failure {}, at most {} restarts, heartbeat timeout {} ms, hung after {} ms, stop hold {} ms\n",
        sv.on_failure, sv.max_restarts, sv.heartbeat_timeout_ms, sv.hung_after_ms, sv.stop_hold_ms
    );
    t += &describe_faults(s);
    t
}

/// The controller, the parameter update, the parameters against their bounds, Theorem 1.
fn describe_controller(s: &Scenario) -> String {
    let sp = &s.spec;
    let mut t = String::new();
    if let Some(a) = &s.arm {
        t += &format!(
            "  controller: K_c {:?}, K_xi {:?}, robust {}, epsilon {}, sum rho {:.3}\n",
            sp.controller.k_c,
            a.k_xi.as_slice(),
            a.robust,
            a.epsilon[0],
            a.rho.sum()
        );
    }
    if let (Some(spec), true) = (
        &sp.controller.adaptation,
        s.arm.as_ref().is_some_and(|a| a.adaptation.is_some()),
    ) {
        let g = &spec.gamma;
        let bounds = match spec.bounds {
            RhoSpec::Exact { factor } => format!("{factor} x |theta0 - theta|"),
            RhoSpec::Box {
                mass_scale,
                payload_kg,
            } => format!("a box of mass scale {mass_scale} and a payload up to {payload_kg} kg"),
        };
        t += &format!(
            "  adaptation: on, gamma mass {}, first moments {}, inertia {}, armature {}, viscous {}; theta_hat kept in theta0 +- {bounds}\n",
            g.mass, g.first_moment, g.inertia, g.armature, g.viscous
        );
    } else if sp.controller.adaptation.is_some() {
        t += "  adaptation: off (enabled = false): the robust law on theta0\n";
    }
    if let Some(p) = report::parameters::check(s, None) {
        t += &format!(
            "  parameters: the true theta is {} theta0 +- rho{}\n",
            if p.within_rho { "inside" } else { "OUTSIDE" },
            match p.within_projection {
                Some(true) => "; inside the adaptation's box",
                Some(false) => "; OUTSIDE the adaptation's box (the update's guarantee needs it)",
                None => "",
            }
        );
    }
    if let Some((omega, lam)) = report::uub_radius(s) {
        t += &format!("  Theorem 1: omega = {omega:.4e} (lambda_min(Q) = {lam:.4})\n");
    }
    t
}

/// The faults in the file, each at its tick.
fn describe_faults(s: &Scenario) -> String {
    let sp = &s.spec;
    let mut t = String::new();
    if sp.faults.is_empty() {
        t += "  faults: none\n";
    }
    for f in &sp.faults {
        let what = match f.kind {
            FaultKind::Kill => format!("SIGKILL to {}", f.process.as_deref().unwrap_or("?")),
            FaultKind::Stall => format!(
                "{} stopped for {} s",
                f.process.as_deref().unwrap_or("?"),
                f.duration_s
            ),
            FaultKind::DropFrames => format!("frames lost for {} s", f.duration_s),
            FaultKind::Outliers => {
                format!("features {} px off for {} s", f.magnitude(), f.duration_s)
            }
            FaultKind::LateTorque => format!("{} torques late (realtime only)", f.ticks),
            FaultKind::NanFrame => "one frame of NaN features".into(),
            FaultKind::NanTorque => "one NaN torque".into(),
            FaultKind::MoveTarget => format!(
                "the target moved {} m along its x axis and turned {} deg about its z axis",
                f.shift(),
                f.turn()
            ),
        };
        t += &format!(
            "  fault: {} at {} s (tick {}): {what}\n",
            f.kind.name(),
            f.at_s,
            f.tick(s.period_s)
        );
    }
    t
}

/// How `executive agent` and `executive watch` end: their account (a head line, the notes,
/// then `tail`) on stderr and exit 0 if all went well, 1 if not; 2 with the error if they
/// could not start.
fn remote_end(
    what: &str,
    outcome: Result<(String, Vec<String>, String, bool), String>,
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
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("{what}: {e}");
            ExitCode::from(2)
        }
    }
}
