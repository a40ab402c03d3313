//! iceoryx2 wiring: one isolated configuration per run, and topics that pair each
//! publish–subscribe service with an event service of the same name for wake-ups.

use crate::clock::{self, Strategy};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::FileDescriptorBased;
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// An error of the IPC layer, with what was being done.
#[derive(Debug, Clone, PartialEq)]
pub struct IpcError(pub String);

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "iceoryx2: {}", self.0)
    }
}

impl std::error::Error for IpcError {}

fn e<E: Debug>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |err| IpcError(format!("{what}: {err:?}"))
}

/// The identity of a run: its own iceoryx2 prefix and root path, so that runs (and tests)
/// on one machine never see each other's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunId(String);

impl RunId {
    /// 1 to 24 characters of `[a-z0-9_]` (the names end up in Unix socket paths, which are
    /// limited to 108 bytes).
    pub fn new(s: &str) -> Result<Self, String> {
        if s.is_empty()
            || s.len() > 24
            || !s
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
        {
            return Err(format!(
                "run id `{s}` must be 1 to 24 characters of a-z, 0-9 and _"
            ));
        }
        Ok(Self(s.to_string()))
    }

    /// A fresh id from the process id and the clock.
    pub fn fresh() -> Self {
        let t = clock::now_ns();
        Self(format!("r{}_{:x}", std::process::id(), t & 0xff_ffff))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The prefix of every shared-memory and socket file of the run.
    pub fn prefix(&self) -> String {
        format!("vfx_{}_", self.0)
    }

    /// The directory under which iceoryx2 keeps the run's static files: per Unix user, so
    /// one user's runs never block another's.
    pub fn root_path(&self) -> String {
        // SAFETY: geteuid has no preconditions.
        let uid = unsafe { libc::geteuid() };
        format!("/tmp/vfx_iox2_{uid}/{}/", self.0)
    }

    pub fn config(&self) -> Result<Config, IpcError> {
        let mut c = Config::default();
        c.global.prefix = FileName::new(self.prefix().as_bytes()).map_err(e("prefix"))?;
        c.global
            .set_root_path(&Path::new(self.root_path().as_bytes()).map_err(e("root path"))?);
        Ok(c)
    }

    /// Every file the run left behind: in its root path and in /dev/shm with its prefix.
    pub fn leftover_files(&self) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        let prefix = self.prefix();
        for dir in ["/dev/shm", "/tmp"] {
            if let Ok(rd) = std::fs::read_dir(dir) {
                for entry in rd.flatten() {
                    if entry.file_name().to_string_lossy().starts_with(&prefix) {
                        out.push(entry.path());
                    }
                }
            }
        }
        let root = std::path::PathBuf::from(self.root_path());
        walk(&root, &mut out);
        out
    }

    /// Makes every file of the run owner-only (iceoryx2 creates its global management
    /// segment world-writable; everything else it already makes 0600).
    pub fn restrict_files(&self) {
        use std::os::unix::fs::PermissionsExt;
        for p in self.leftover_files() {
            if let Ok(meta) = std::fs::metadata(&p) {
                if meta.is_file() && meta.permissions().mode() & 0o077 != 0 {
                    let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600));
                }
            }
        }
    }

    /// Removes what [`RunId::leftover_files`] finds.
    pub fn remove_files(&self) {
        for p in self.leftover_files() {
            let _ = std::fs::remove_file(&p);
        }
        let _ = std::fs::remove_dir_all(self.root_path());
    }
}

fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for entry in rd.flatten() {
            let p = entry.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
}

/// A node of the run, with termination signals left to the process.
pub fn node(run: &RunId, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let cfg = run.config()?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(e("node name"))?)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(e("creating the node"))
}

/// Service sizing: subscribers of control topics keep one or two samples (latest value);
/// the recorder keeps up to this many, enough for its polling period at 1 kHz.
pub const RECORDER_BUFFER: usize = 2048;
const MAX_SUBSCRIBERS: usize = 4;
const MAX_PUBLISHERS: usize = 2;

fn service_name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(e("service name"))
}

/// A publisher and the notifier of its paired event service.
pub struct Publisher<T: Debug + ZeroCopySend + Copy + 'static> {
    data: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    pub sent: u64,
}

/// A subscriber and the listener of its paired event service.
pub struct Subscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    data: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
}

fn open<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    max_buffer: usize,
) -> Result<
    (
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    ),
    IpcError,
> {
    let sn = service_name(name)?;
    // The status topic has one publisher per process; every other topic one (two while a
    // restarted process replaces a dead one).
    let max_publishers = if name == crate::contract::services::NODE_STATUS {
        8
    } else {
        MAX_PUBLISHERS
    };
    let history = usize::from(crate::contract::services::keeps_newest(name));
    let data = node
        .service_builder(&sn)
        .publish_subscribe::<T>()
        .max_publishers(max_publishers)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(max_buffer)
        .subscriber_max_borrowed_samples(2)
        .history_size(history)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|err| IpcError(format!("opening {name}: {err:?}")))?;
    let event = node
        .service_builder(&sn)
        .event()
        .max_notifiers(max_publishers + 2)
        .max_listeners(MAX_SUBSCRIBERS + 2)
        .open_or_create()
        .map_err(|err| IpcError(format!("opening the event service {name}: {err:?}")))?;
    Ok((data, event))
}

impl<T: Debug + ZeroCopySend + Copy + crate::contract::Stamped + 'static> Publisher<T> {
    pub fn create(node: &Node<ipc::Service>, name: &str) -> Result<Self, IpcError> {
        Self::create_sized(node, name, RECORDER_BUFFER)
    }

    /// With a service whose subscribers keep at most `max_buffer` samples (every party of a
    /// service must agree on it). The run's topics use [`RECORDER_BUFFER`].
    pub fn create_sized(
        node: &Node<ipc::Service>,
        name: &str,
        max_buffer: usize,
    ) -> Result<Self, IpcError> {
        let (data, event) = open::<T>(node, name, max_buffer)?;
        let data = data
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|err| IpcError(format!("creating a publisher on {name}: {err:?}")))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|err| IpcError(format!("creating a notifier on {name}: {err:?}")))?;
        Ok(Self {
            data,
            notifier,
            sent: 0,
        })
    }

    /// Copies `value` into a loaned sample stamped with this publisher's sample number, sends
    /// it and wakes the listeners.
    pub fn publish(&mut self, value: &T) -> Result<(), IpcError> {
        let s = self.data.loan_uninit().map_err(e("loan"))?;
        let mut v = *value;
        v.stamp(self.sent);
        let s = s.write_payload(v);
        s.send().map_err(e("send"))?;
        self.sent += 1;
        // A listener that is gone is not an error of ours; the data was sent.
        let _ = self.notifier.notify();
        Ok(())
    }

    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.data
            .update_connections()
            .map_err(e("update_connections"))
    }
}

/// How a wait ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Data is there to receive.
    Ready,
    TimedOut,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Subscriber<T> {
    /// `buffer`: how many samples the subscriber keeps before the oldest is overwritten.
    pub fn create(node: &Node<ipc::Service>, name: &str, buffer: usize) -> Result<Self, IpcError> {
        Self::create_sized(node, name, buffer, RECORDER_BUFFER)
    }

    /// See [`Publisher::create_sized`].
    pub fn create_sized(
        node: &Node<ipc::Service>,
        name: &str,
        buffer: usize,
        max_buffer: usize,
    ) -> Result<Self, IpcError> {
        let (service, event) = open::<T>(node, name, max_buffer)?;
        let data = service
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, max_buffer))
            .create()
            .map_err(|err| IpcError(format!("creating a subscriber on {name}: {err:?}")))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|err| IpcError(format!("creating a listener on {name}: {err:?}")))?;
        Ok(Self {
            data,
            listener,
            service,
        })
    }

    /// The next sample, if any.
    pub fn receive(&self) -> Result<Option<T>, IpcError> {
        Ok(self.data.receive().map_err(e("receive"))?.map(|s| *s))
    }

    /// Looks at the next sample in place, without copying it out of shared memory.
    pub fn receive_with<R>(&self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, IpcError> {
        Ok(self.data.receive().map_err(e("receive"))?.map(|s| f(&s)))
    }

    /// Drains everything waiting and returns the newest sample.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        while let Some(s) = self.receive()? {
            last = Some(s);
        }
        Ok(last)
    }

    pub fn has_samples(&self) -> Result<bool, IpcError> {
        self.data.has_samples().map_err(e("has_samples"))
    }

    /// How many publishers the service has (for readiness).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.data
            .update_connections()
            .map_err(e("update_connections"))
    }

    /// Waits until a sample is there or CLOCK_MONOTONIC reaches `until_ns`, with the
    /// strategy: `Event` blocks on the listener, `Spin` polls, `Hybrid` polls for
    /// `spin_ns` then blocks. Events coalesce, so after a wake-up the caller drains.
    ///
    /// The block is the listener's socket wait (SO_RCVTIMEO), whose timeout the kernel
    /// rounds up to scheduler ticks: when nothing comes, it can end milliseconds late (a
    /// 500 µs wait measured up to 12 ms here). Wake-ups by data are immediate. For a deadline
    /// that must hold to the microsecond, use [`Subscriber::wait_until_precise`].
    pub fn wait_until(&self, strategy: Strategy, until_ns: u64) -> Result<Wait, IpcError> {
        self.wait(strategy, until_ns, false)
    }

    /// [`Subscriber::wait_until`], but the block is ppoll over the listener's descriptor,
    /// whose timeout is a high-resolution timer: the wait ends at `until_ns` to within the
    /// wake-up latency. Used by the plant for the torque deadline, alone on its CPU.
    pub fn wait_until_precise(&self, strategy: Strategy, until_ns: u64) -> Result<Wait, IpcError> {
        self.wait(strategy, until_ns, true)
    }

    fn wait(&self, strategy: Strategy, until_ns: u64, precise: bool) -> Result<Wait, IpcError> {
        let spin_until = match strategy {
            Strategy::Event => 0,
            Strategy::Spin => until_ns,
            Strategy::Hybrid { spin_ns } => clock::now_ns().saturating_add(spin_ns).min(until_ns),
        };
        // Spinning touches only shared memory: no syscall until the spin phase is over.
        loop {
            if self.has_samples()? {
                return Ok(Wait::Ready);
            }
            let now = clock::now_ns();
            if now >= until_ns {
                return Ok(Wait::TimedOut);
            }
            if now < spin_until {
                std::hint::spin_loop();
                continue;
            }
            break;
        }
        // Blocking: consume stale wake-ups first (samples already drained leave their events
        // behind), look once more, then sleep.
        // SAFETY: the descriptor belongs to the listener, which outlives this call.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let _ = self.listener.try_wait(|_| {});
        loop {
            if self.has_samples()? {
                return Ok(Wait::Ready);
            }
            let now = clock::now_ns();
            if now >= until_ns {
                return Ok(Wait::TimedOut);
            }
            let left = until_ns - now;
            if precise {
                let ts = libc::timespec {
                    tv_sec: (left / 1_000_000_000) as libc::time_t,
                    tv_nsec: (left % 1_000_000_000) as libc::c_long,
                };
                let mut pfd = libc::pollfd {
                    fd,
                    events: libc::POLLIN,
                    revents: 0,
                };
                // SAFETY: one valid pollfd, a valid timeout, no signal mask change.
                let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
                if r < 0 {
                    let err = std::io::Error::last_os_error();
                    if err.raw_os_error() == Some(libc::EINTR) {
                        // A signal (the stop request) interrupts the wait; the caller checks.
                        return Ok(Wait::TimedOut);
                    }
                    return Err(IpcError(format!("ppoll on the listener: {err}")));
                }
                if r > 0 {
                    // Consume the wake-up, or ppoll would return at once again.
                    let _ = self.listener.try_wait(|_| {});
                }
                continue;
            }
            if left < 1_000 {
                // SO_RCVTIMEO of zero would block forever; finish by polling.
                std::hint::spin_loop();
                continue;
            }
            match self
                .listener
                .timed_wait(|_| {}, std::time::Duration::from_nanos(left))
            {
                // A signal (the stop request) interrupts the wait; the caller checks for it.
                Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {
                    return Ok(Wait::TimedOut);
                }
                Err(err) => return Err(IpcError(format!("timed_wait: {err:?}"))),
                Ok(_) => {}
            }
        }
    }
}
