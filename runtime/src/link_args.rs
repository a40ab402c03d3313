//! vfx-link's command line: one type, which the executive writes ([`LinkArgs::to_args`], in
//! [`crate::placement`]) and the link reads (`LinkArgs::parse`), so the two cannot drift.

use clap::Parser;
use std::path::PathBuf;

/// Carries a run's topics to and from another host over Zenoh.
#[derive(Parser, Clone, Debug, Default, PartialEq)]
#[command(name = "vfx-link")]
pub struct LinkArgs {
    /// The run's identity on this host (each host has its own iceoryx2).
    #[arg(long)]
    pub run_id: String,
    /// Topics the other host publishes and this one's processes read (joint_state,
    /// camera_frame, pose_estimate, controller_telemetry, ground_truth, run_control,
    /// node_status, recorded), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub inbound: Vec<String>,
    /// Topics this host publishes for the other, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub outbound: Vec<String>,
    /// Zenoh endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh endpoints of the other host's link, e.g. `tcp/10.0.0.1:7447` (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh configuration file (JSON5) instead of the settings above.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Exit 0 this long (s) after the run's final joint state went through (joint_state
    /// must be carried); otherwise run until SIGINT or SIGTERM.
    #[arg(long)]
    pub until_final: Option<f64>,
    /// Exit 3 when the other host's link, once heard, has been silent this long (s): nothing
    /// came from it, no beat and no sample; its run ended without its final state reaching
    /// here, or the network between them is cut. Each link beats every 100 ms; without this
    /// flag silence is not acted on.
    #[arg(long)]
    pub silence: Option<f64>,
    /// Where to write link.json at the end: the offset between the hosts' clocks, measured
    /// from the beats, and the histogram of each inbound topic's hop (`link_<topic>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// This link only sends (`--inbound` is refused), and nothing the other host publishes
    /// comes in through it: its Zenoh session's access control drops every sample that
    /// arrives. The robot host's end of a monitoring host's copies; it may carry
    /// torque_command (a copy to watch: nothing comes back through this link). Stopped by
    /// SIGINT or SIGTERM, it beats once more saying the run is over.
    #[arg(long, conflicts_with = "monitor")]
    pub read_only: bool,
    /// This link only receives (`--outbound` is refused): the monitoring host's end of a
    /// `--read-only` link, which may bring torque_command too. It hears that link's beats but
    /// cannot answer them, so the two clocks are not compared and no hop is timed; what came
    /// in is counted per topic.
    #[arg(long)]
    pub monitor: bool,
}

impl LinkArgs {
    /// The command line that [`LinkArgs::parse`] reads back as `self` (without the program's
    /// name).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec!["--run-id".to_string(), self.run_id.clone()];
        for (flag, topics) in [("--inbound", &self.inbound), ("--outbound", &self.outbound)] {
            if !topics.is_empty() {
                a.extend([flag.to_string(), topics.join(",")]);
            }
        }
        for (flag, ends) in [("--listen", &self.listen), ("--connect", &self.connect)] {
            for e in ends {
                a.extend([flag.to_string(), e.clone()]);
            }
        }
        let paths = [("--zenoh-config", &self.zenoh_config), ("--out", &self.out)];
        for (flag, p) in paths {
            if let Some(p) = p {
                a.extend([flag.to_string(), p.display().to_string()]);
            }
        }
        for (flag, s) in [
            ("--until-final", self.until_final),
            ("--silence", self.silence),
        ] {
            if let Some(s) = s {
                a.extend([flag.to_string(), s.to_string()]);
            }
        }
        for (flag, on) in [("--read-only", self.read_only), ("--monitor", self.monitor)] {
            if on {
                a.push(flag.to_string());
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_back(a: &LinkArgs) -> LinkArgs {
        let argv = std::iter::once("vfx-link".to_string()).chain(a.to_args());
        LinkArgs::try_parse_from(argv).unwrap()
    }

    #[test]
    fn what_the_executive_writes_the_link_reads_back() {
        let a = LinkArgs {
            run_id: "r1".into(),
            inbound: vec!["pose_estimate".into(), "node_status".into()],
            outbound: vec!["joint_state".into()],
            listen: vec!["tcp/0.0.0.0:7447".into(), "udp/0.0.0.0:7447".into()],
            connect: vec!["tcp/10.0.0.2:7447".into()],
            zenoh_config: Some("/etc/z.json5".into()),
            until_final: Some(0.5),
            silence: Some(1.25),
            out: Some("/tmp/out dir".into()),
            read_only: false,
            monitor: false,
        };
        assert_eq!(read_back(&a), a);
        let ro = LinkArgs {
            run_id: "r2".into(),
            outbound: vec!["joint_state".into()],
            read_only: true,
            ..Default::default()
        };
        assert_eq!(read_back(&ro), ro);
        let m = LinkArgs {
            run_id: "r3".into(),
            inbound: vec!["joint_state".into()],
            monitor: true,
            ..Default::default()
        };
        assert_eq!(read_back(&m), m);
    }
}
