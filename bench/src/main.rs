//! `bench`: benchmarks and batch simulation. `bench sim <scenario> --out DIR` runs the closed
//! loop in one process and writes the run report.

use bench::sim;
use clap::{Parser, Subcommand};
use executive::report;
use executive::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "bench",
    about = "Deadline, jitter and compute benchmarks; batch simulation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the closed loop in one process as fast as possible and write the run report.
    Sim {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder for report.json, report.txt, trajectory.csv and the SVG plots.
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        /// Override the scenario's duration (s).
        #[arg(long)]
        duration: Option<f64>,
        /// Skip the comparison run with the robust term off.
        #[arg(long)]
        no_compare: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Sim {
            scenario,
            out,
            duration,
            no_compare,
        } => match run_sim(&scenario, &out, duration, no_compare) {
            Ok(ok) => {
                if ok {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                }
            }
            Err(e) => {
                eprintln!("bench sim: {e}");
                ExitCode::from(2)
            }
        },
    }
}

fn run_sim(
    path: &PathBuf,
    out: &PathBuf,
    duration: Option<f64>,
    no_compare: bool,
) -> Result<bool, String> {
    let mut s = Scenario::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(d) = duration {
        let mut spec = s.spec.clone();
        spec.duration_s = d;
        s = Scenario::validate(spec).map_err(|e| format!("--duration: {e}"))?;
    }
    let run = sim::run(&s);
    let (derived, mut summary) = sim::analyse(&s, &run);
    if !no_compare {
        if let Some(nominal) = sim::without_robust_term(&s) {
            let nrun = sim::run(&nominal);
            let (_, nsum) = sim::analyse(&nominal, &nrun);
            let j = &nsum.json;
            summary.json["comparison"] = serde_json::json!({
                "nominal": { "final": j["final"], "ultimate": j["ultimate"], "uub": j["uub"], "converged": j["converged"] },
                "robust": { "final": summary.json["final"], "ultimate": summary.json["ultimate"], "uub": summary.json["uub"], "converged": summary.json["converged"] },
            });
        }
    }
    report::write(out, &s, &summary, &run.rows, &derived, &run.frames)
        .map_err(|e| format!("writing {}: {e}", out.display()))?;
    print!("{}", report::text(&summary));
    println!("report written to {}", out.display());
    Ok(summary.converged)
}
