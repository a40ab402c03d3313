//! `vfx-link`: carries chosen topics of a run between this host's iceoryx2 and another host's,
//! over Zenoh, with iceoryx2's own link (`iceoryx2-link`, its Zenoh carrier). One runs on each
//! host, for the same topics; what one host publishes on a topic the other host's subscribers
//! receive, copied (not zero-copy) through one Zenoh session between the two.
//!
//! Before the link starts, this process creates every topic it carries with the run's service
//! limits (a mirror the link made first would have iceoryx2's defaults, which the run's
//! processes cannot open). The link's mirrors relay the data and the event services separately,
//! so a notification can come before its sample: after each propagation this process notifies
//! every inbound topic whose sample arrived, so no subscriber sleeps on a sample that is there.

mod beat;
mod log;

use beat::{Beats, LinkBeat};
use clap::Parser;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::prelude::*;
use iceoryx2::service::header::payload_header::PayloadHeader;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use runtime::clock;
use runtime::contract::{
    CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate, Recorded,
    RunControl, TorqueCommand, services,
};
use runtime::ipc::{self as vipc, RunId};
use runtime::link_args::LinkArgs as Args;
use runtime::monitor::Path;
use runtime::summary::{LinkClock, LinkSummary, PathSummary};
use std::process::ExitCode;
use std::time::Duration;

/// How the link ended: its error, and the exit code that says which kind.
enum Failure {
    /// A bad flag, a service or Zenoh refused: exit 2.
    Setup(String),
    /// The other host's link went silent: exit 3.
    Silence(String),
}

impl From<String> for Failure {
    fn from(e: String) -> Self {
        Failure::Setup(e)
    }
}

impl From<&str> for Failure {
    fn from(e: &str) -> Self {
        Failure::Setup(e.into())
    }
}

fn main() -> ExitCode {
    // Before anything of iceoryx2 logs: repeats of a line within a second are counted, not
    // printed (a stalled or loaded link's carrier warns once per sample it drops).
    log::install();
    let args = Args::parse();
    // What it writes (link.json, histograms, iceoryx2's files) is owner-only from the start.
    runtime::owned::owner_only_umask();
    // SIGINT and SIGTERM only set a flag: the wait below sees it and the link ends in order.
    runtime::driver::install_signal_handlers();
    let r = run(&args);
    log::LOG.flush();
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Setup(e)) => {
            eprintln!("vfx-link: {e}");
            ExitCode::from(runtime::exit::ERROR)
        }
        Err(Failure::Silence(e)) => {
            eprintln!("vfx-link: {e}");
            ExitCode::from(runtime::placement::LINK_SILENT)
        }
    }
}

/// A topic the link may carry: its service name and how to make it with the run's limits.
struct Topic {
    short: &'static str,
    service: &'static str,
    /// Opens the topic's services (kept open while the link runs) and the watch of its
    /// samples (`watch`: inbound ones, and the joint state for --until-final).
    open: fn(&Node<ipc::Service>, &'static str, bool, bool, UniqueNodeId) -> Result<Opened, String>,
}

/// What a topic keeps open: its services and the watch of its samples.
struct Opened {
    _services: Box<dyn std::any::Any>,
    watch: Option<Watch>,
    /// Its data and event services, which the link bridges.
    hashes: [ServiceHash; 2],
}

/// What a watch saw since it last looked.
#[derive(Default)]
struct Seen {
    /// Samples that came.
    count: u64,
    final_state: bool,
}

/// How a watch times the samples it sees: the clock offset to the other host (theirs minus
/// ours) and the paths it records into.
struct Timing<'a> {
    now: u64,
    offset_ns: Option<i64>,
    paths: &'a mut LinkPaths,
    /// The watched topic's hop path.
    hop: Option<usize>,
}

/// A topic's samples as they arrive: a subscriber that sees what the link (or a local
/// process) publishes and, inbound, the notifier that wakes the topic's readers once a
/// sample from the other host is there.
struct Watch {
    seen: Box<dyn FnMut(&mut Timing<'_>) -> Result<Seen, String>>,
    notifier: Option<iceoryx2::port::notifier::Notifier<ipc::Service>>,
    /// Inbound: `link_<topic>`.
    path: Option<usize>,
}

/// The link's paths: per inbound topic its hop, and capture → estimate here.
struct LinkPaths {
    all: Vec<Path>,
    capture_to_estimate: Option<usize>,
    last_frame: i64,
    before_their_stamp: u64,
}

impl LinkPaths {
    /// A sample stamped `publish_ns` on the other host, here at `now`, on path `i`.
    fn hop(&mut self, i: usize, publish_ns: u64, now: u64, offset_ns: Option<i64>) {
        let Some(off) = offset_ns else {
            return;
        };
        let ns = i128::from(now) - i128::from(publish_ns) + i128::from(off);
        if ns < 0 {
            self.before_their_stamp += 1;
        }
        self.all[i].record(u64::try_from(ns.max(0)).unwrap_or(u64::MAX));
    }
}

/// What the link reads of a sample: its stamp, whether it is the run's final joint state,
/// and for an estimate the frame it used (its number and capture time, this host's clock
/// where the frames come from).
trait Carried {
    fn publish_ns(&self) -> u64;
    fn is_final(&self) -> bool {
        false
    }
    fn frame(&self) -> Option<(i64, u64)> {
        None
    }
}
impl Carried for JointState {
    fn publish_ns(&self) -> u64 {
        self.publish_ns
    }
    fn is_final(&self) -> bool {
        self.flags & runtime::contract::flags::FINAL != 0
    }
}
impl Carried for PoseEstimate {
    fn publish_ns(&self) -> u64 {
        self.publish_ns
    }
    fn frame(&self) -> Option<(i64, u64)> {
        (self.frame_seq >= 0).then_some((self.frame_seq, self.frame_capture_ns))
    }
}
macro_rules! carried {
    ($($t:ty),*) => {
        $(impl Carried for $t {
            fn publish_ns(&self) -> u64 {
                self.publish_ns
            }
        })*
    };
}
carried!(
    CameraFrame,
    TorqueCommand,
    ControllerTelemetry,
    GroundTruth,
    RunControl,
    NodeStatus,
    Recorded
);

fn open_topic<T: std::fmt::Debug + ZeroCopySend + Copy + Carried + 'static>(
    node: &Node<ipc::Service>,
    name: &'static str,
    inbound: bool,
    watch_final: bool,
    bridges: UniqueNodeId,
) -> Result<Opened, String> {
    let (data, event) =
        vipc::open::<T>(node, name, vipc::RECORDER_BUFFER).map_err(|e| e.to_string())?;
    let watch = if inbound || watch_final {
        // Room for what one propagation brings (the carrier's inbox holds 64 a topic): each
        // sample is counted and timed, and the final state is not overwritten by a later one
        // before it is seen.
        let sub = data
            .subscriber_builder()
            .buffer_size(128)
            .create()
            .map_err(|e| format!("{name}: the link's watch: {e:?}"))?;
        let notifier = if inbound {
            Some(
                event
                    .notifier_builder()
                    .create()
                    .map_err(|e| format!("{name}: the link's notifier: {e:?}"))?,
            )
        } else {
            None
        };
        Some(Watch {
            seen: Box::new(move |t: &mut Timing<'_>| {
                let mut seen = Seen::default();
                while let Some(x) = sub.receive().map_err(|e| format!("{name}: {e:?}"))? {
                    seen.final_state |= x.payload().is_final();
                    // What came from the other host, not what this host's processes publish
                    // on the same topic (every process's status, a local reader's own).
                    if inbound && x.header().node_id() == bridges {
                        seen.count += 1;
                        t.sample(x.payload());
                    }
                }
                Ok(seen)
            }),
            notifier,
            path: None,
        })
    } else {
        None
    };
    Ok(Opened {
        hashes: [data.service_hash().clone(), event.service_hash().clone()],
        _services: Box::new((data, event)),
        watch,
    })
}

impl Timing<'_> {
    /// Times an inbound sample: its hop, and for an estimate that used a new frame, capture →
    /// estimate here.
    fn sample<T: Carried>(&mut self, x: &T) {
        let p = &mut *self.paths;
        if let Some(i) = self.hop {
            p.hop(i, x.publish_ns(), self.now, self.offset_ns);
        }
        if let (Some(i), Some((seq, capture_ns))) = (p.capture_to_estimate, x.frame())
            && seq != p.last_frame
        {
            p.last_frame = seq;
            p.all[i].record(self.now.saturating_sub(capture_ns));
        }
    }
}

/// The hop path of a carried topic: `link_<short name>`.
fn hop_path(service: &str) -> String {
    format!("link_{}", service.trim_start_matches("vfx/"))
}

const TOPICS: [Topic; 9] = [
    Topic {
        short: "joint_state",
        service: services::JOINT_STATE,
        open: open_topic::<JointState>,
    },
    Topic {
        short: "camera_frame",
        service: services::CAMERA_FRAME,
        open: open_topic::<CameraFrame>,
    },
    Topic {
        short: "pose_estimate",
        service: services::POSE_ESTIMATE,
        open: open_topic::<PoseEstimate>,
    },
    Topic {
        short: "controller_telemetry",
        service: services::CONTROLLER_TELEMETRY,
        open: open_topic::<ControllerTelemetry>,
    },
    Topic {
        short: "ground_truth",
        service: services::GROUND_TRUTH,
        open: open_topic::<GroundTruth>,
    },
    Topic {
        short: "run_control",
        service: services::RUN_CONTROL,
        open: open_topic::<RunControl>,
    },
    Topic {
        short: "node_status",
        service: services::NODE_STATUS,
        open: open_topic::<NodeStatus>,
    },
    Topic {
        short: "torque_command",
        service: services::TORQUE_COMMAND,
        open: open_topic::<TorqueCommand>,
    },
    Topic {
        short: "recorded",
        service: services::RECORDED,
        open: open_topic::<Recorded>,
    },
];

/// The topic a flag names, or an error naming the flag and the value. torque_command only
/// as a copy for a monitoring host (`copies`: a --read-only or a --monitor link).
fn topic(flag: &str, name: &str, copies: bool) -> Result<&'static Topic, String> {
    let short = name.strip_prefix("vfx/").unwrap_or(name);
    if short == "torque_command" && !copies {
        return Err(format!(
            "{flag} torque_command: the torque loop never crosses hosts (the plant and the \
             controller share one); only a --read-only link sends copies of it, to a --monitor link"
        ));
    }
    TOPICS.iter().find(|t| t.short == short).ok_or_else(|| {
        let known: Vec<&str> = TOPICS.iter().map(|t| t.short).collect();
        format!(
            "{flag} {name}: not a topic the link carries ({})",
            known.join(", ")
        )
    })
}

/// The Zenoh session's configuration: peer mode, our endpoints only, no scouting (two runs'
/// links on one network must not find each other: the keys carry service names, not runs).
/// A --read-only link's session also drops every sample that comes in (Zenoh's access
/// control, whatever the configuration file says).
fn zenoh_config(a: &Args) -> Result<zenoh::Config, String> {
    let mut c = own_zenoh_config(a)?;
    if a.read_only {
        for (key, value) in READ_ONLY {
            c.insert_json5(key, value)
                .map_err(|e| format!("--read-only: Zenoh setting {key} = {value}: {e}"))?;
        }
    }
    Ok(c)
}

/// Zenoh's access control for a --read-only link: everything is allowed but a sample (put or
/// delete) coming in from any other session, on any key; the other side may still subscribe,
/// which is how the copies go out.
const READ_ONLY: [(&str, &str); 5] = [
    ("access_control/enabled", "true"),
    ("access_control/default_permission", "\"allow\""),
    (
        "access_control/rules",
        r#"[{ id: "nothing_comes_in", messages: ["put", "delete"], flows: ["ingress"], permission: "deny", key_exprs: ["**"] }]"#,
    ),
    ("access_control/subjects", r#"[{ id: "any_session" }]"#),
    (
        "access_control/policies",
        r#"[{ rules: ["nothing_comes_in"], subjects: ["any_session"] }]"#,
    ),
];

fn own_zenoh_config(a: &Args) -> Result<zenoh::Config, String> {
    if let Some(p) = &a.zenoh_config {
        return zenoh::Config::from_file(p)
            .map_err(|e| format!("--zenoh-config {}: {e}", p.display()));
    }
    if a.listen.is_empty() && a.connect.is_empty() {
        return Err("give --listen or --connect (the Zenoh endpoints of the two links)".into());
    }
    let mut c = zenoh::Config::default();
    let list = |v: &[String]| serde_list(v);
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", list(&a.listen)),
        ("connect/endpoints", list(&a.connect)),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        // Every sample goes at once, not held back to batch with the next.
        ("transport/link/tx/queue/batching/enabled", "false".into()),
        // A sample is never dropped on the way: Zenoh's default for a put is to drop it when
        // the queue has had no room for 1 ms (a link process the VM did not run for a
        // millisecond lost lockstep's one sample in flight, about one run in ten); a put now
        // waits for room, which only this process feels (the run's processes never wait for
        // the link).
        (
            "qos/network",
            r#"[{ messages: ["put"], overwrite: { congestion_control: "block", express: true } }]"#
                .into(),
        ),
        ("transport/link/tx/queue/size/data", "16".into()),
        // A batch of 8 KiB holds any sample (the largest, the telemetry, is 1.7 KB), and the
        // receiving side keeps 64 of them. With Zenoh's defaults (64 KiB batches, a buffer
        // of one) every batch that came while the one before was still held (the carrier's
        // inbox holds what it received until this process takes it) was a fresh 64 KiB,
        // zeroed: most of what a link cost, in page faults and memset.
        ("transport/link/tx/batch_size", "8192".into()),
        ("transport/link/rx/buffer_size", (8192 * 64).to_string()),
        // A link that connects before the other end listens tries again soon (Zenoh's peers
        // wait 1 s, then up to 4 s, between tries: a lockstep run can be over by then).
        (
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2 }".into(),
        ),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("Zenoh setting {key} = {value}: {e}"))?;
    }
    Ok(c)
}

/// `["a", "b"]`, each endpoint quoted for JSON5.
fn serde_list(v: &[String]) -> String {
    let quoted: Vec<String> = v.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(", "))
}

/// The run's iceoryx2 configuration, with the defaults a mirror gets no larger than the run's
/// services: the link opens the ones this process created with these, and opening asks for no
/// more than a service has.
fn link_config(run: &RunId) -> Result<iceoryx2::config::Config, String> {
    let mut c = run.config().map_err(|e| e.to_string())?;
    let l = vipc::limits(services::JOINT_STATE, vipc::RECORDER_BUFFER);
    let ps = &mut c.defaults.publish_subscribe;
    ps.max_publishers = l.max_publishers;
    ps.max_subscribers = l.max_subscribers;
    ps.subscriber_max_buffer_size = l.subscriber_max_buffer_size;
    ps.subscriber_max_borrowed_samples = l.subscriber_max_borrowed_samples;
    ps.publisher_history_size = 0;
    ps.enable_safe_overflow = l.safe_overflow;
    let ev = &mut c.defaults.event;
    ev.event_id_max_value = l.event_id_max_value;
    ev.max_notifiers = l.max_notifiers;
    ev.max_listeners = l.max_listeners;
    Ok(c)
}

/// The link's beat to the other host's ([`beat`]) goes on [`beat_service`] of the topics this
/// link sends out, every 100 ms; the other link reads it on the same name (for it, the topics
/// that come in). Two links of one run carry mirrored topic sets, so they agree on both names,
/// and the two names differ.
/// The beat service named after the first of `topics` (in [`TOPICS`]' order).
fn beat_service(topics: &[&'static Topic]) -> Option<String> {
    TOPICS
        .iter()
        .find(|t| topics.iter().any(|c| c.short == t.short))
        .map(|t| format!("vfx/link_beat/{}", t.short))
}

// The beat of a --read-only link, which a --monitor link hears (and cannot answer). Apart
// from the two-way links' beats, which may be on the same host's iceoryx2.
use runtime::placement::READ_ONLY_BEAT;

/// Discovery once every carried service is bridged and the other link is heard.
const DISCOVER_SETTLED: Duration = Duration::from_secs(1);
/// Not heard for this long (three of its beats), the other link may be cut off: discovery
/// every 100 ms again.
const DISCOVER_WHEN_QUIET_FOR: Duration = Duration::from_millis(300);

/// The run-local event the wake-up thread notifies.
const WAKE: &str = "vfx/link_wake";

/// How long the wake-up thread waits before it looks for arrivals whose wake-up was lost.
const WAKE_RECHECK: Duration = Duration::from_millis(runtime::placement::LINK_WAKE_RECHECK_MS);

/// Waits on the link's own wake-up and notifies [`WAKE`] for each (until the process ends).
///
/// The wait is timed: the process-local event the carrier signals can lose a wake-up for
/// good (seen here as a link that dropped two arrivals in three for seconds, its wake-up
/// thread asleep in `recv` while arrivals kept coming): a notifier that was preempted after
/// writing its byte but before marking the event notified, while this thread read the byte
/// and went back to wait, leaves the event marked notified with nothing to read, and every
/// later notifier then skips the write. A wait that times out clears the mark; if
/// activations were waiting behind it they are passed on, and the wait is counted in `found`
/// (with any whose wake-up came just as it ran out).
fn pass_on_wakes(
    remote: iceoryx2::port::listener::Listener<iceoryx2_link_backend::WakeService>,
    config: &iceoryx2::config::Config,
    found: &std::sync::atomic::AtomicU64,
) {
    let Ok(node) = NodeBuilder::new()
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
    else {
        return;
    };
    let Some(notifier) = ServiceName::new(WAKE)
        .ok()
        .and_then(|n| {
            node.service_builder(&n)
                .event()
                .event_id_max_value(0)
                .open_or_create()
                .ok()
        })
        .and_then(|s| s.notifier_builder().create().ok())
    else {
        return;
    };
    loop {
        let since = std::time::Instant::now();
        match remote.timed_wait(|_| {}, WAKE_RECHECK) {
            Ok(0) => {}
            Ok(_) => {
                // Activations found as the wait ran out: their wake-up was lost (or came late).
                if since.elapsed() >= WAKE_RECHECK {
                    found.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                let _ = notifier.notify();
            }
            // A signal: a SIGSTOP/SIGCONT pair (a stalled host, the fault `stall` on the slot
            // this link stands in) interrupts the wait. The link goes on, and so do its
            // wake-ups: without them it would notice arrivals only on its 100 ms interval.
            Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
            Err(e) => {
                eprintln!(
                    "vfx-link: the wake-up thread ended ({e:?}): arrivals are noticed on the 100 ms interval only"
                );
                return;
            }
        }
    }
}

/// What the flags ask for, checked before anything is made.
struct Plan {
    run: RunId,
    /// Each topic carried, and whether it comes in.
    carried: Vec<(&'static Topic, bool)>,
    beat_out: Option<String>,
    beat_in: Option<String>,
    zenoh: zenoh::Config,
}

impl Plan {
    fn of(a: &Args) -> Result<Self, Failure> {
        let run = RunId::new(&a.run_id).map_err(|e| format!("--run-id: {e}"))?;
        let mut carried: Vec<(&'static Topic, bool)> = vec![];
        for (flag, list, inbound) in [
            ("--inbound", &a.inbound, true),
            ("--outbound", &a.outbound, false),
        ] {
            for name in list {
                let t = topic(flag, name, a.read_only || a.monitor)?;
                if carried.iter().any(|(c, _)| c.short == t.short) {
                    return Err(format!("{flag} {name}: named twice").into());
                }
                carried.push((t, inbound));
            }
        }
        if carried.is_empty() {
            return Err("give the topics to carry: --inbound and --outbound".into());
        }
        if a.read_only && !a.inbound.is_empty() {
            return Err("--read-only: nothing comes in through this link; drop --inbound".into());
        }
        if a.monitor && !a.outbound.is_empty() {
            return Err(
                "--monitor: this link only receives a --read-only link's copies; drop --outbound"
                    .into(),
            );
        }
        if a.until_final.is_some() && !carried.iter().any(|(t, _)| t.short == "joint_state") {
            return Err(
                "--until-final: joint_state is not carried, so the final state is never seen"
                    .into(),
            );
        }
        if let Some(g) = a.until_final
            && !(0.0..=3600.0).contains(&g)
        {
            return Err(format!("--until-final {g}: must be 0 to 3600 s").into());
        }
        if let Some(g) = a.silence
            && !(0.5..=3600.0).contains(&g)
        {
            return Err(format!(
                "--silence {g}: must be 0.5 to 3600 s (the links beat every {} ms)",
                runtime::placement::LINK_BEAT_EVERY_MS
            )
            .into());
        }
        let (beat_out, beat_in) = if a.read_only {
            (Some(READ_ONLY_BEAT.to_string()), None)
        } else if a.monitor {
            (None, Some(READ_ONLY_BEAT.to_string()))
        } else {
            (
                beat_service(&Self::side(&carried, false)),
                beat_service(&Self::side(&carried, true)),
            )
        };
        let plan = Self {
            run,
            beat_out,
            beat_in,
            carried,
            zenoh: zenoh_config(a)?,
        };
        // Either set may be empty (a link that only sends or only receives): no beat that way.
        if a.silence.is_some() && plan.beat_in.is_none() {
            return Err(
                "--silence: nothing is carried in, so the other host's link is never heard".into(),
            );
        }
        Ok(plan)
    }

    fn side(carried: &[(&'static Topic, bool)], inbound: bool) -> Vec<&'static Topic> {
        carried
            .iter()
            .filter(|(_, i)| *i == inbound)
            .map(|(t, _)| *t)
            .collect()
    }

    fn names(&self, inbound: bool) -> Vec<String> {
        Self::side(&self.carried, inbound)
            .iter()
            .map(|t| t.short.to_string())
            .collect()
    }

    /// The paths this link times: each inbound topic's hop, and capture → estimate here when
    /// the estimates come in (the frames are captured on this host then).
    fn paths(&self, opened: &mut [Opened]) -> LinkPaths {
        let mut all = vec![];
        for ((t, inbound), o) in self.carried.iter().zip(opened.iter_mut()) {
            if let (true, Some(w)) = (*inbound, &mut o.watch) {
                w.path = Some(all.len());
                all.push(Path::named(&hop_path(t.service), None));
            }
        }
        let estimates_in = self
            .carried
            .iter()
            .any(|(t, i)| *i && t.service == services::POSE_ESTIMATE);
        let capture_to_estimate = estimates_in.then(|| {
            all.push(Path::named("capture_to_estimate_here", None));
            all.len() - 1
        });
        LinkPaths {
            all,
            capture_to_estimate,
            last_frame: -1,
            before_their_stamp: 0,
        }
    }
}

/// Opens `name`'s beat service, made as the run's topics are.
fn beat_service_of(
    own: &Node<ipc::Service>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, LinkBeat, ()>,
    String,
> {
    Ok(vipc::open::<LinkBeat>(own, name, 1)
        .map_err(|e| e.to_string())?
        .0)
}

/// A node of this process, named `name`, in the run's configuration.
fn node_named(
    name: &str,
    config: &iceoryx2::config::Config,
) -> Result<Node<ipc::Service>, Failure> {
    Ok(NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| format!("{e:?}"))?)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("creating the node {name}: {e:?}"))?)
}

/// Local wake-ups: a listener on the event of each topic this host publishes for the other.
fn local_wake_ups(
    own: &Node<ipc::Service>,
    plan: &Plan,
) -> Result<Vec<iceoryx2::port::listener::Listener<ipc::Service>>, Failure> {
    let mut locals = vec![];
    for (t, _) in plan.carried.iter().filter(|(_, i)| !*i) {
        let ev = own
            .service_builder(&ServiceName::new(t.service).map_err(|e| format!("{e:?}"))?)
            .event()
            .open()
            .map_err(|e| format!("{}: {e:?}", t.service))?;
        locals.push(
            ev.listener_builder()
                .create()
                .map_err(|e| format!("{}: {e:?}", t.service))?,
        );
    }
    Ok(locals)
}

/// The link's wake-up (an arrival from the other host) is a process-local event, which this
/// process's wait set, on the run's services, does not see: a thread ([`pass_on_wakes`]) waits
/// on it and passes each wake-up on as [`WAKE`], an event of the run's own (not carried).
/// Returns the listener on [`WAKE`] and the thread's count of waits that found arrivals on
/// the recheck.
fn start_passing_on_wakes(
    own: &Node<ipc::Service>,
    remote: iceoryx2::port::listener::Listener<iceoryx2_link_backend::WakeService>,
    config: &iceoryx2::config::Config,
) -> Result<
    (
        iceoryx2::port::listener::Listener<ipc::Service>,
        std::sync::Arc<std::sync::atomic::AtomicU64>,
    ),
    Failure,
> {
    let wake = own
        .service_builder(&ServiceName::new(WAKE).map_err(|e| format!("{e:?}"))?)
        .event()
        .event_id_max_value(0)
        .open_or_create()
        .map_err(|e| format!("{WAKE}: {e:?}"))?;
    let woken = wake
        .listener_builder()
        .create()
        .map_err(|e| format!("{WAKE}: {e:?}"))?;
    let thread_cfg = config.clone();
    let found = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let counted = found.clone();
    std::thread::Builder::new()
        .name("link-wake".into())
        .spawn(move || pass_on_wakes(remote, &thread_cfg, &counted))
        .map_err(|e| format!("the wake-up thread: {e}"))?;
    Ok((woken, found))
}

fn run(a: &Args) -> Result<(), Failure> {
    let plan = Plan::of(a)?;
    let run = &plan.run;
    run.prepare()
        .map_err(|e| format!("run {}: {e}", run.as_str()))?;
    // Held while this process lives, as every node process of the run holds it: the run's
    // files are not cleaned away under it.
    let _nodes = run
        .node_lock()
        .map_err(|e| format!("run {}: {e}", run.as_str()))?;
    let cfg = link_config(run)?;
    // This process's own node: the run's services, made as the run makes them, and the watches.
    let own = node_named("vfx-link", &cfg)?;
    // The node of the link's bridges, which publish here what comes from the other host.
    let link_node = node_named("vfx-link-bridges", &cfg)?;
    let mut opened = open_carried(a, &plan, &own, *link_node.id())?;
    let locals = local_wake_ups(&own, &plan)?;
    let mut paths = plan.paths(&mut opened);
    let mut c = connect(&plan, &cfg, &own, link_node, &opened)?;
    let remote = c
        .link
        .listener()
        .map_err(|e| format!("the link's wake-up: {e:?}"))?;
    let (woken, found_on_recheck) = start_passing_on_wakes(&own, remote, &cfg)?;
    let ws = wait_set()?;
    let g_remote = ws
        .attach_notification(&woken)
        .map_err(|e| format!("{e:?}"))?;
    let mut g_locals = vec![];
    for l in &locals {
        g_locals.push(ws.attach_notification(l).map_err(|e| format!("{e:?}"))?);
    }
    let g_discover = ws
        .attach_interval(Duration::from_millis(
            runtime::placement::LINK_BEAT_EVERY_MS,
        ))
        .map_err(|e| format!("{e:?}"))?;
    let _ = c.link.discover();
    let discovered = std::time::Instant::now();
    eprintln!(
        "vfx-link: run {}: {} in, {} out",
        run.as_str(),
        plan.names(true).join(","),
        plan.names(false).join(",")
    );
    let mut st = Pump {
        failure: None,
        received: vec![0u64; plan.carried.len()],
        final_at: None,
        beats: Beats::default(),
        heard: None,
        discovered,
    };
    let mut on_event = |id: WaitSetAttachmentId<ipc::Service>| {
        // A SIGINT or SIGTERM that came while this callback ran did not interrupt a wait: it
        // is seen here, at the latest on the next interval (100 ms).
        if runtime::driver::stop_requested() {
            return CallbackProgression::Stop;
        }
        if id.has_event_from(&g_remote) {
            let _ = woken.try_wait(|_| {});
        }
        for (l, g) in locals.iter().zip(&g_locals) {
            if id.has_event_from(g) {
                let _ = l.try_wait(|_| {});
            }
        }
        let interval = id.has_event_from(&g_discover);
        st.after_wake(interval, a, run, &mut c, &mut opened, &mut paths)
    };
    // Any signal interrupts the wait, a SIGSTOP/SIGCONT pair too (a stalled host, or the
    // fault `stall` on the observer's slot): only SIGINT and SIGTERM end the link.
    let r = loop {
        match ws.wait_and_process(&mut on_event) {
            Ok(iceoryx2::waitset::WaitSetRunResult::Interrupt)
                if !runtime::driver::stop_requested() =>
            {
                continue;
            }
            other => break other,
        }
    };
    let waited = r.map(|_| ()).map_err(|e| format!("waiting: {e:?}"));
    let found = found_on_recheck.load(std::sync::atomic::Ordering::Relaxed);
    end(a, st, &mut c, &plan, &paths, found, waited)
}

/// The end of the link: the read-only link's last beat, its summary, and how it ended.
fn end(
    a: &Args,
    pump: Pump,
    c: &mut Connected,
    plan: &Plan,
    paths: &LinkPaths,
    found: u64,
    waited: Result<(), String>,
) -> Result<(), Failure> {
    // A read-only link is stopped when the run is over (the executive stops it after the
    // run): it says so in a last beat, so that a monitoring host whose copy of the final state
    // was lost on the way ends its part all the same.
    let Pump {
        failure,
        received,
        mut beats,
        ..
    } = pump;
    if a.read_only && failure.is_none() && runtime::driver::stop_requested() {
        let mut propagate = || {
            let _ = c.link.propagate();
        };
        last_beat(&mut propagate, c.beat_pub.as_ref(), &mut beats);
    }
    let written = a
        .out
        .as_deref()
        .map(|dir| write_summary(dir, plan, paths, &beats, &received, found));
    if let Some(e) = failure {
        return Err(e);
    }
    waited.map_err(Failure::Setup)?;
    match written {
        Some(Err(e)) => Err(Failure::Setup(e)),
        _ => Ok(()),
    }
}

/// This host's end of the link, its session up, and the beats' ports.
struct Connected {
    link: Link<ipc::Service, Tunnel<ZenohCarrier>>,
    /// The services the link must bridge (the carried topics' and the beats').
    bridged: Vec<ServiceHash>,
    beat_pub: Option<BeatPublisher>,
    beat_sub: Option<BeatSubscriber>,
}

/// The Zenoh session, the link over it (bridging only the run's carried topics and beats),
/// and the beats' services, made once the session is up (its endpoints are listening):
/// whoever started this link may take it for ready then.
fn connect(
    plan: &Plan,
    config: &iceoryx2::config::Config,
    own: &Node<ipc::Service>,
    link_node: Node<ipc::Service>,
    opened: &[Opened],
) -> Result<Connected, Failure> {
    let mut names: Vec<String> = plan
        .carried
        .iter()
        .map(|(t, _)| t.service.to_string())
        .collect();
    names.extend(plan.beat_out.iter().chain(&plan.beat_in).cloned());
    let carrier = ZenohCarrier::create(plan.zenoh.clone())
        .map_err(|e| format!("the Zenoh session: {e:?}"))?;
    let link = Link::new(link_node, Tunnel::new(carrier, config))
        .with_filter(move |n: &ServiceName| names.iter().any(|m| m == n.as_str()));
    let mut bridged: Vec<ServiceHash> = opened.iter().flat_map(|o| o.hashes.clone()).collect();
    // A beat's service, counted among those the link must bridge.
    let mut beat = |n: &str| -> Result<_, Failure> {
        let s = beat_service_of(own, n)?;
        bridged.push(s.service_hash().clone());
        Ok(s)
    };
    let beat_pub = plan
        .beat_out
        .as_deref()
        .map(|n| {
            beat(n)?
                .publisher_builder()
                .create()
                .map_err(|e| Failure::from(format!("{n}: {e:?}")))
        })
        .transpose()?;
    let beat_sub = plan
        .beat_in
        .as_deref()
        .map(|n| {
            beat(n)?
                .subscriber_builder()
                .create()
                .map_err(|e| Failure::from(format!("{n}: {e:?}")))
        })
        .transpose()?;
    Ok(Connected {
        link,
        bridged,
        beat_pub,
        beat_sub,
    })
}

/// What the link's event loop keeps between events.
struct Pump {
    failure: Option<Failure>,
    /// Per carried topic (in the plan's order), the samples that came in.
    received: Vec<u64>,
    /// When the final state (or the other link's word of it) was seen.
    final_at: Option<std::time::Instant>,
    beats: Beats,
    /// When the other link was last heard from (a beat or a sample).
    heard: Option<std::time::Instant>,
    /// When the services were last discovered.
    discovered: std::time::Instant,
}

type BeatPublisher = iceoryx2::port::publisher::Publisher<ipc::Service, LinkBeat, ()>;
type BeatSubscriber = iceoryx2::port::subscriber::Subscriber<ipc::Service, LinkBeat, ()>;

impl Pump {
    /// Every 100 ms: a discovery when `busy` (a carried service not bridged yet, or the
    /// other link not heard) or once a second, this link's beat, and the end `--until-final`
    /// gives after the final state. True: the link is done.
    fn interval(
        &mut self,
        a: &Args,
        busy: bool,
        discover: &mut dyn FnMut(),
        beat_pub: Option<&BeatPublisher>,
    ) -> bool {
        // A discovery lists every service of the run and reads the details of every node on
        // each (at 10 Hz, half of what this process costs); a failed one leaves the link
        // usable, the next one tries again.
        if busy || self.discovered.elapsed() >= DISCOVER_SETTLED {
            discover();
            self.discovered = std::time::Instant::now();
        }
        if let (Some(t), Some(g)) = (self.final_at, a.until_final)
            && t.elapsed().as_secs_f64() >= g
        {
            return true;
        }
        if let Some(p) = beat_pub {
            let _ = p.send_copy(self.beats.next(clock::now_ns(), self.final_at.is_some()));
        }
        false
    }

    /// The other link's beats, as soon as they come (both ways alike: a beat read late would
    /// make the way here look longer than the way there).
    fn read_beats(&mut self, a: &Args, sub: &BeatSubscriber) {
        while let Ok(Some(b)) = sub.receive() {
            self.beats.heard(b.payload(), clock::now_ns());
            if self.heard.is_none() {
                eprintln!("vfx-link: the other host's link is heard");
            }
            self.heard = Some(std::time::Instant::now());
            // The other link saw the final state: the run is over, whether or not the state
            // itself reached here.
            if b.flags & beat::FINAL != 0 && a.until_final.is_some() && self.final_at.is_none() {
                self.final_at = self.heard;
            }
        }
    }

    /// After a wake-up (`interval`: the 100 ms tick's): discovery and the beat, the link's
    /// propagation, the beats, silence, and the samples that came.
    fn after_wake(
        &mut self,
        interval: bool,
        a: &Args,
        run: &RunId,
        c: &mut Connected,
        opened: &mut [Opened],
        paths: &mut LinkPaths,
    ) -> CallbackProgression {
        if interval {
            let quiet = c.beat_sub.is_some()
                && self
                    .heard
                    .is_none_or(|t| t.elapsed() >= DISCOVER_WHEN_QUIET_FOR);
            let settled = c.bridged.iter().all(|h| c.link.bridges().contains(h));
            if self.interval(
                a,
                !settled || quiet,
                &mut || {
                    let _ = c.link.discover();
                },
                c.beat_pub.as_ref(),
            ) {
                return CallbackProgression::Stop;
            }
        }
        let _ = c.link.propagate();
        if let Some(sub) = &c.beat_sub {
            self.read_beats(a, sub);
        }
        // Silence only after what came has been read: a beat that waited behind a stall of
        // this process is not silence.
        if interval && self.silent(a, run) {
            return CallbackProgression::Stop;
        }
        let mut timing = Timing {
            now: clock::now_ns(),
            offset_ns: self.beats.clock.best().map(|e| e.offset_ns),
            paths,
            hop: None,
        };
        match take_arrivals(opened, &mut self.received, &mut timing) {
            Ok(a) => {
                // Any arrival is word from the other link: a beat can be among what an
                // overfull inbox drops.
                self.heard = a.any.then(std::time::Instant::now).or(self.heard);
                if a.final_state && self.final_at.is_none() {
                    self.final_at = Some(std::time::Instant::now());
                }
                CallbackProgression::Continue
            }
            Err(e) => {
                self.failure = Some(Failure::Setup(e));
                CallbackProgression::Stop
            }
        }
    }

    /// `--silence` seconds without a word from the other link: the failure, and true.
    fn silent(&mut self, a: &Args, run: &RunId) -> bool {
        let (Some(t), Some(g)) = (self.heard, a.silence) else {
            return false;
        };
        if t.elapsed().as_secs_f64() < g {
            return false;
        }
        self.failure = Some(Failure::Silence(format!(
            "run {}: nothing from the other host's link for {g} s (--silence; {} beats heard \
             before): its run ended without its final state reaching here, or the network is cut",
            run.as_str(),
            self.beats.heard
        )));
        true
    }
}

/// The carried topics' services, made as the run makes them, with their watches.
fn open_carried(
    a: &Args,
    plan: &Plan,
    own: &Node<ipc::Service>,
    bridges: UniqueNodeId,
) -> Result<Vec<Opened>, Failure> {
    let mut opened = vec![];
    for (t, inbound) in &plan.carried {
        let watch_final = a.until_final.is_some() && t.short == "joint_state";
        opened.push((t.open)(own, t.service, *inbound, watch_final, bridges)?);
    }
    Ok(opened)
}

fn wait_set() -> Result<WaitSet<ipc::Service>, Failure> {
    Ok(WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("the wait set: {e:?}"))?)
}

/// What the watches saw in one look.
struct Arrivals {
    /// Something came from the other host.
    any: bool,
    final_state: bool,
}

/// Every watch's new samples: counted per topic, passed on to local listeners.
fn take_arrivals(
    opened: &mut [Opened],
    received: &mut [u64],
    timing: &mut Timing<'_>,
) -> Result<Arrivals, String> {
    let mut a = Arrivals {
        any: false,
        final_state: false,
    };
    for (o, n_in) in opened.iter_mut().zip(received) {
        let Some(w) = &mut o.watch else { continue };
        timing.hop = w.path;
        let seen = (w.seen)(timing)?;
        if let Some(n) = &w.notifier {
            *n_in += seen.count;
            if seen.count > 0 {
                let _ = n.notify();
                a.any = true;
            }
        }
        a.final_state |= seen.final_state;
    }
    Ok(a)
}

/// A last beat flagged final, given time to go out before the session closes.
fn last_beat(propagate: &mut dyn FnMut(), beat_pub: Option<&BeatPublisher>, beats: &mut Beats) {
    if let Some(p) = beat_pub {
        let _ = p.send_copy(beats.next(clock::now_ns(), true));
    }
    for _ in 0..3 {
        propagate();
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `<dir>/link.json` and the paths' histograms.
fn write_summary(
    dir: &std::path::Path,
    plan: &Plan,
    paths: &LinkPaths,
    beats: &Beats,
    received: &[u64],
    wakes_found_on_recheck: u64,
) -> Result<(), String> {
    let best = beats.clock.best();
    let summary = LinkSummary {
        inbound: plan.names(true),
        outbound: plan.names(false),
        received: plan
            .carried
            .iter()
            .zip(received)
            .filter(|((_, inbound), _)| *inbound)
            .map(|((t, _), n)| (t.short.to_string(), *n))
            .collect(),
        paths: paths
            .all
            .iter()
            .map(|p| (p.name.clone(), PathSummary::of(p)))
            .collect(),
        clock: LinkClock {
            offset_ns: best.map(|e| e.offset_ns),
            offset_error_bound_ns: best.map(|e| e.rtt_ns / 2),
            exchanges: beats.clock.exchanges,
            beats_sent: beats.sent,
            beats_heard: beats.heard,
        },
        before_their_stamp: paths.before_their_stamp,
        wakes_found_on_recheck,
    };
    let all: Vec<&Path> = paths.all.iter().collect();
    summary
        .write(dir, &all)
        .map_err(|e| format!("--out {}: {e}", dir.display()))
}
