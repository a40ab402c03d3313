//! iceoryx2 wiring: one isolated configuration per run, and topics that pair each
//! publish–subscribe service with an event service of the same name for wake-ups.

use crate::clock::{self, Strategy};
use crate::owned;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::FileDescriptorBased;
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// An error of the IPC layer: what was being done, and iceoryx2's error (or the system's) as
/// its source.
#[derive(Debug)]
pub struct IpcError {
    what: String,
    source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
    /// The source as iceoryx2 prints it (its `Debug` names the variant, e.g.
    /// `IncompatibleTypes`).
    detail: String,
}

impl IpcError {
    /// An error of ours, with no source.
    pub fn new(what: impl Into<String>) -> Self {
        Self {
            what: what.into(),
            source: None,
            detail: String::new(),
        }
    }

    /// What was being done when `source` failed (iceoryx2's error); with how little
    /// `/dev/shm` has left when that is below [`SHM_NEARLY_FULL`], the likely cause (iceoryx2's
    /// error does not say it).
    pub fn caused<E: std::error::Error + Send + Sync + 'static>(
        what: impl Into<String>,
        source: E,
    ) -> Self {
        let mut what = what.into();
        if let Ok(free) = owned::free_bytes(std::path::Path::new(SHM_DIR))
            && free < SHM_NEARLY_FULL
        {
            what += &format!(" ({SHM_DIR} has {free} bytes free)");
        }
        Self {
            what,
            detail: format!("{source:?}"),
            source: Some(Box::new(source)),
        }
    }

    /// [`IpcError::caused`] by an error of the system or of ours, printed as it prints itself.
    pub fn because<E: std::error::Error + Send + Sync + 'static>(
        what: impl Into<String>,
        source: E,
    ) -> Self {
        Self {
            what: what.into(),
            detail: source.to_string(),
            source: Some(Box::new(source)),
        }
    }
}

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.detail.is_empty() {
            write!(f, "iceoryx2: {}", self.what)
        } else {
            write!(f, "iceoryx2: {}: {}", self.what, self.detail)
        }
    }
}

impl std::error::Error for IpcError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source
            .as_deref()
            .map(|e| e as &(dyn std::error::Error + 'static))
    }
}

fn e<E: std::error::Error + Send + Sync + 'static>(what: &str) -> impl FnOnce(E) -> IpcError + '_ {
    move |err| IpcError::caused(what, err)
}

/// How often a node tries for its share of the nodes lock (1 ms apart) before it gives up.
const NODE_LOCK_TRIES: usize = 20;

/// The identity of a run: its own iceoryx2 prefix and root path, so that runs (and tests)
/// on one machine never see each other's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunId(String);

/// A run id that is not 1 to 24 characters of `[a-z0-9_]` (its first 80 characters).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadRunId(pub String);

impl std::fmt::Display for BadRunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "run id `{}` must be 1 to 24 characters of a-z, 0-9 and _",
            self.0
        )
    }
}

impl std::error::Error for BadRunId {}

impl RunId {
    /// 1 to 24 characters of `[a-z0-9_]` (the names end up in Unix socket paths, which are
    /// limited to 108 bytes).
    pub fn new(s: &str) -> Result<Self, BadRunId> {
        if s.is_empty()
            || s.len() > 24
            || !s
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
        {
            return Err(BadRunId(s.chars().take(80).collect()));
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

    /// The prefix of every shared-memory and socket file of the run: `vfx<euid>_<id>_`.
    /// `/dev/shm` is one flat directory for all users, so the user is part of the name: a
    /// run of another user with the same id neither sees nor blocks this one.
    pub fn prefix(&self) -> String {
        format!("vfx{}_{}_", owned::euid(), self.0)
    }

    /// The directory under which every run of this user keeps its iceoryx2 root and its
    /// locks: `$XDG_RUNTIME_DIR/vfx` when that is set, ours, writable by nobody else and no
    /// longer than [`BASE_DIR_MAX`] bytes (iceoryx2's socket paths under it must fit the 108 bytes of a Unix
    /// socket address); otherwise `/tmp/vfx_<euid>`. Not created here.
    pub fn base_dir() -> std::path::PathBuf {
        let tmp = format!("/tmp/vfx_{}", owned::euid());
        if let Some(xdg) = std::env::var_os("XDG_RUNTIME_DIR") {
            let xdg = std::path::PathBuf::from(xdg);
            let base = xdg.join("vfx");
            if xdg.is_absolute()
                && base.as_os_str().len() <= BASE_DIR_MAX
                && owned::check_dir(&xdg).is_ok()
            {
                return base;
            }
        }
        std::path::PathBuf::from(tmp)
    }

    /// The run's iceoryx2 root: `<base>/<id>/`.
    pub fn root_dir(&self) -> std::path::PathBuf {
        Self::base_dir().join(&self.0)
    }

    pub fn root_path(&self) -> String {
        format!("{}/", self.root_dir().display())
    }

    /// Creates the base and the run's root owner-only (0700), or checks the ones there: a
    /// symlink, a directory of another user or one others may write is refused.
    pub fn prepare(&self) -> Result<std::path::PathBuf, owned::OwnedError> {
        owned::owner_only_dir(&Self::base_dir())?;
        let root = self.root_dir();
        owned::owner_only_dir(&root)?;
        Ok(root)
    }

    /// The run's lock, held by its executive for the whole run: `<base>/<id>.lock`.
    pub fn lock_path(&self) -> std::path::PathBuf {
        Self::base_dir().join(format!("{}.lock", self.0))
    }

    /// Held shared by every node process of the run while it lives: `<base>/<id>.nodes.lock`.
    pub fn nodes_lock_path(&self) -> std::path::PathBuf {
        Self::base_dir().join(format!("{}.nodes.lock", self.0))
    }

    /// Takes the run's own lock (see [`RunId::lock_path`]); `Ok(None)` while another
    /// executive holds it.
    pub fn lock(&self) -> Result<Option<owned::Lock>, owned::OwnedError> {
        owned::owner_only_dir(&Self::base_dir())?;
        owned::Lock::try_take(&self.lock_path(), true)
    }

    /// The nodes lock held exclusively (by `run` and `clean`): `Ok(None)` while a node
    /// process of the run (started by an executive or by hand) lives.
    pub fn nodes_lock_exclusive(&self) -> Result<Option<owned::Lock>, owned::OwnedError> {
        owned::owner_only_dir(&Self::base_dir())?;
        owned::Lock::try_take(&self.nodes_lock_path(), true)
    }

    /// A node process's share of the nodes lock, for as long as it lives.
    pub fn node_lock(&self) -> Result<owned::Lock, owned::OwnedError> {
        owned::owner_only_dir(&Self::base_dir())?;
        // A node of the run that leaves holds it exclusively for a moment, to remove the file
        // if it was the last: a few tries, 1 ms apart, before taking it for `executive clean`.
        for _ in 0..NODE_LOCK_TRIES - 1 {
            if let Some(l) = owned::Lock::try_take(&self.nodes_lock_path(), false)? {
                return Ok(l);
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        owned::Lock::try_take(&self.nodes_lock_path(), false)?.ok_or_else(|| {
            owned::OwnedError::Io {
                path: self.nodes_lock_path(),
                source: std::io::Error::new(
                    std::io::ErrorKind::WouldBlock,
                    "the run is being cleaned up (executive clean holds its lock)",
                ),
            }
        })
    }

    /// The longest socket path iceoryx2 makes for the run: the root, the prefix, a decimal
    /// unique id (up to 33 digits in practice) and `.event`, with the terminating NUL.
    pub fn longest_socket_path(&self) -> usize {
        self.root_path().len() + self.prefix().len() + 33 + ".event".len() + 1
    }

    pub fn config(&self) -> Result<Config, IpcError> {
        let longest = self.longest_socket_path();
        if longest > UNIX_SOCKET_PATH_MAX {
            return Err(IpcError::new(format!(
                "run id `{}` is {} characters too long for this user's iceoryx2 root {} \
                 (its socket paths would reach {longest} of {UNIX_SOCKET_PATH_MAX} bytes)",
                self.0,
                (longest - UNIX_SOCKET_PATH_MAX).div_ceil(2),
                self.root_path()
            )));
        }
        check_shm_space()?;
        let root = self
            .prepare()
            .map_err(|err| IpcError::because("the run's root directory", err))?;
        let mut c = Config::default();
        c.global.prefix = FileName::new(self.prefix().as_bytes()).map_err(e("prefix"))?;
        let root = format!("{}/", root.display());
        c.global
            .set_root_path(&Path::new(root.as_bytes()).map_err(e("root path"))?);
        Ok(c)
    }

    /// Every file the run left behind that is ours: in `/dev/shm` the regular files with the
    /// run's prefix owned by this user (another user's file there, or a symlink, is not the
    /// run's), and everything under the run's root (never followed through a symlink, and
    /// only when the base and the root are directories of ours that nobody else can write).
    pub fn leftover_files(&self) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        let prefix = self.prefix();
        if let Ok(rd) = std::fs::read_dir(SHM_DIR) {
            for entry in rd.flatten() {
                if entry.file_name().to_string_lossy().starts_with(&prefix)
                    && own_file(&entry).is_some()
                {
                    out.push(entry.path());
                }
            }
        }
        if self.root_is_ours() {
            walk(&self.root_dir(), &mut out);
        }
        out
    }

    /// Refuses the run when `/dev/shm` holds a name of iceoryx2's for it (the run's prefix,
    /// 40 hex digits and `_`) that is not a regular file of this user's (another user's file,
    /// a FIFO, a symlink, a directory): iceoryx2 would open it (and write into it, or wait on
    /// it for ever). Names the entry, what it is and its owner. Other names with the prefix
    /// are not iceoryx2's and are left alone.
    pub fn check_shm_names(&self) -> Result<(), IpcError> {
        use std::os::unix::fs::{FileTypeExt, MetadataExt};
        let Ok(rd) = std::fs::read_dir(SHM_DIR) else {
            return Ok(());
        };
        for entry in rd.flatten() {
            if !self.is_iceoryx2_name(&entry.file_name().to_string_lossy()) {
                continue;
            }
            // Not followed: a symlink is seen as one.
            let Ok(m) = entry.metadata() else { continue };
            let t = m.file_type();
            let what = if t.is_symlink() {
                "a symlink"
            } else if t.is_fifo() {
                "a FIFO"
            } else if t.is_dir() {
                "a directory"
            } else if !t.is_file() {
                "not a regular file"
            } else if m.uid() != owned::euid() {
                "a file"
            } else {
                continue;
            };
            return Err(IpcError::new(format!(
                "{} is {what} of uid {}, not a segment of this user's (uid {}) for run `{}`; refusing to use it (remove it, have its owner remove it, or choose another --run-id)",
                entry.path().display(),
                m.uid(),
                owned::euid(),
                self.as_str()
            )));
        }
        Ok(())
    }

    /// A name of iceoryx2's for this run in `/dev/shm`: the prefix, 40 hex digits and `_`.
    fn is_iceoryx2_name(&self, name: &str) -> bool {
        name.strip_prefix(&self.prefix()).is_some_and(|rest| {
            rest.len() > 40
                && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
                && rest.as_bytes()[40] == b'_'
        })
    }

    fn root_is_ours(&self) -> bool {
        owned::check_dir(&Self::base_dir()).is_ok() && owned::check_dir(&self.root_dir()).is_ok()
    }

    /// Makes the run's iceoryx2 files owner-only where iceoryx2 does not: it gives its
    /// node-counter segment in `/dev/shm` global access on purpose (an explicit fchmod the
    /// umask cannot reach). Opened without following a symlink, checked and changed through
    /// the descriptor.
    pub fn restrict_files(&self) {
        use std::os::unix::fs::MetadataExt;
        let prefix = self.prefix();
        if let Ok(rd) = std::fs::read_dir(SHM_DIR) {
            for entry in rd.flatten() {
                let shared = own_file(&entry).is_some_and(|m| m.mode() & 0o077 != 0);
                if shared && entry.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = owned::restrict_file(&entry.path());
                }
            }
        }
    }

    /// Removes what [`RunId::leftover_files`] finds, and the run's root. A symlink is removed
    /// itself, never what it points to.
    pub fn remove_files(&self) {
        for p in self.leftover_files() {
            let _ = std::fs::remove_file(&p);
        }
        if self.root_is_ours() {
            // remove_dir_all does not follow symlinks; the root itself was checked above.
            let _ = std::fs::remove_dir_all(self.root_dir());
        }
    }
}

/// What a run's iceoryx2 segments take in `/dev/shm`, with room to spare: the executive and
/// the three processes of `puma-eye-in-hand` hold about 44 MB (measured, 2026-12-17, contract
/// v4, 6 subscribers a topic: 2048 samples of recorder buffer per subscriber dominate, the
/// 1704-byte telemetry most; 29 MB with 4); a restarted process adds its own (the
/// controller's telemetry publisher about 21 MB).
pub const SHM_BYTES_NEEDED: u64 = 80 << 20;

/// Below this much free (bytes) an iceoryx2 error is reported with how full `/dev/shm` is.
pub const SHM_NEARLY_FULL: u64 = 4 << 20;

/// Refuses to create anything in a `/dev/shm` that cannot hold a run: a segment past the
/// end of a full tmpfs is a SIGBUS at its first touch, not an error.
pub fn check_shm_space() -> Result<(), IpcError> {
    let free = owned::free_bytes(std::path::Path::new(SHM_DIR))
        .map_err(|err| IpcError::because(format!("cannot read how full {SHM_DIR} is"), err))?;
    if free < SHM_BYTES_NEEDED {
        return Err(IpcError::new(format!(
            "{SHM_DIR} has {free} bytes free; a run needs about {SHM_BYTES_NEEDED} for its \
             shared-memory segments (free some, or enlarge the tmpfs)"
        )));
    }
    Ok(())
}

/// `sizeof(sockaddr_un.sun_path)` on Linux.
pub const UNIX_SOCKET_PATH_MAX: usize = 108;

/// The longest `$XDG_RUNTIME_DIR/vfx` taken as the base directory (bytes): iceoryx2's socket
/// paths below it, with the longest run id, must fit [`UNIX_SOCKET_PATH_MAX`].
pub const BASE_DIR_MAX: usize = 24;

/// Where iceoryx2 keeps its shared memory on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// The metadata of a regular file (not a symlink, not a directory) of this user; a
/// directory entry's metadata does not follow a symlink.
fn own_file(entry: &std::fs::DirEntry) -> Option<std::fs::Metadata> {
    use std::os::unix::fs::MetadataExt;
    entry
        .metadata()
        .ok()
        .filter(|m| m.is_file() && m.uid() == owned::euid())
}

/// Everything below `dir`, directories descended by their entry type (a symlink to a
/// directory is listed as the link, not entered).
fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    if let Ok(rd) = std::fs::read_dir(dir) {
        for entry in rd.flatten() {
            let p = entry.path();
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
}

/// How long the making of a node may take (s) before the process gives up on it: iceoryx2
/// waits without its own timeout on a segment that never becomes valid (an empty file or a
/// FIFO of another user's under the run's name).
pub const NODE_WITHIN_S: u64 = 10;

/// A node of the run, with termination signals left to the process. The run's names in
/// `/dev/shm` are checked before and after: one that is not a regular file of this user's is
/// refused by name and owner. Made on a thread of its own, so that a wait inside iceoryx2
/// that never ends becomes an error after [`NODE_WITHIN_S`].
pub fn node(run: &RunId, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let cfg = run.config()?;
    let node_name = NodeName::new(name).map_err(e("node name"))?;
    run.check_shm_names()?;
    let made = within(std::time::Duration::from_secs(NODE_WITHIN_S), move || {
        NodeBuilder::new()
            .name(&node_name)
            .config(&cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
    })
    .map_err(|err| IpcError::because("starting the thread that makes the node", err))?;
    let node = match made {
        Some(made) => made.map_err(e("creating the node"))?,
        None => {
            // The thread stays blocked inside iceoryx2; the process is about to end on this.
            run.check_shm_names()?;
            return Err(IpcError::new(format!(
                "iceoryx2 did not make node `{name}` of run `{}` within {NODE_WITHIN_S} s (a segment in {SHM_DIR} named {}* that never becomes valid; `executive clean --run-id {}` removes this user's)",
                run.as_str(),
                run.prefix(),
                run.as_str()
            )));
        }
    };
    // Someone else's name may have appeared while iceoryx2 made the node.
    run.check_shm_names()?;
    // The first node of a run creates iceoryx2's node-counter segment with global access.
    run.restrict_files();
    Ok(node)
}

/// `f`'s result, on a thread of its own, if it comes within `limit` (None: it did not, and
/// the thread is left to finish or not).
fn within<T: Send + 'static>(
    limit: std::time::Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> std::io::Result<Option<T>> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("iceoryx2 node".into())
        .spawn(move || {
            let _ = tx.send(f());
        })?;
    Ok(rx.recv_timeout(limit).ok())
}

/// Service sizing: subscribers of control topics keep one or two samples (latest value);
/// the recorder keeps up to this many, enough for its polling period at 1 kHz.
pub const RECORDER_BUFFER: usize = 2048;
/// Per topic: the processes that read it (at most the observer, the controller and the
/// recorder), a link to another host (its bridge, and its watch of the samples), a read-only
/// link to monitoring hosts, and one to spare while a restarted process replaces a dead one.
pub const MAX_SUBSCRIBERS: usize = 6;
/// The one process that writes a topic, a link's and a read-only link's bridge (each can
/// write what comes in), and one to spare (a restart, or a client's STOP beside the
/// executive's).
pub const MAX_PUBLISHERS: usize = 4;

fn service_name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(e("service name"))
}

/// Waits (ppoll, a high-resolution timeout) at most `left_ns` for `fd` to be readable:
/// whether it is. A signal ends the wait with EINTR.
pub fn poll_readable(fd: i32, left_ns: u64) -> std::io::Result<bool> {
    let ts = libc::timespec {
        tv_sec: (left_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (left_ns % 1_000_000_000) as libc::c_long,
    };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd, a valid timeout, no signal mask change.
    match unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) } {
        r if r < 0 => Err(std::io::Error::last_os_error()),
        r => Ok(r > 0),
    }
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

/// How a topic's two services are created: the same for every party, so that whoever comes
/// first creates them as the others expect (the contract's JSON lists them per topic).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ServiceLimits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// The most samples a subscriber may keep (the recorder's buffer).
    pub subscriber_max_buffer_size: usize,
    pub subscriber_max_borrowed_samples: usize,
    /// 1: a subscriber that joins late receives the newest sample.
    pub history_size: usize,
    pub safe_overflow: bool,
    /// Only event id 0 is ever notified.
    pub event_id_max_value: usize,
    pub max_notifiers: usize,
    pub max_listeners: usize,
}

/// The limits of topic `name` (its data and its event service).
pub fn limits(name: &str, max_buffer: usize) -> ServiceLimits {
    // The status topic has one publisher per process; every other topic one, beside the
    // links' bridges (see MAX_PUBLISHERS).
    let max_publishers = if name == crate::contract::services::NODE_STATUS {
        8
    } else {
        MAX_PUBLISHERS
    };
    ServiceLimits {
        max_publishers,
        max_subscribers: MAX_SUBSCRIBERS,
        subscriber_max_buffer_size: max_buffer,
        subscriber_max_borrowed_samples: 2,
        history_size: usize::from(crate::contract::services::keeps_newest(name)),
        safe_overflow: true,
        // Every wake-up of a listener resets each id's counter (one atomic swap per id):
        // iceoryx2's default of 256 ids cost about 1 µs a wake-up here, three times a tick.
        event_id_max_value: 0,
        max_notifiers: max_publishers + 2,
        max_listeners: MAX_SUBSCRIBERS + 2,
    }
}

/// Opens (or creates, with the run's [`limits`]) topic `name`'s publish-subscribe and event
/// services without a port on either: for a process that must have them made as the run
/// expects before something else opens them (the link's mirrors).
pub fn open<T: Debug + ZeroCopySend + Copy + 'static>(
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
    let l = limits(name, max_buffer);
    let data = node
        .service_builder(&sn)
        .publish_subscribe::<T>()
        .max_publishers(l.max_publishers)
        .max_subscribers(l.max_subscribers)
        .subscriber_max_buffer_size(l.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(l.subscriber_max_borrowed_samples)
        .history_size(l.history_size)
        .enable_safe_overflow(l.safe_overflow)
        .open_or_create()
        .map_err(|err| IpcError::caused(format!("opening {name}"), err))?;
    let event = node
        .service_builder(&sn)
        .event()
        .event_id_max_value(l.event_id_max_value)
        .max_notifiers(l.max_notifiers)
        .max_listeners(l.max_listeners)
        .open_or_create()
        .map_err(|err| IpcError::caused(format!("opening the event service {name}"), err))?;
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
            .map_err(|err| IpcError::caused(format!("creating a publisher on {name}"), err))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|err| IpcError::caused(format!("creating a notifier on {name}"), err))?;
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
            .map_err(|err| IpcError::caused(format!("creating a subscriber on {name}"), err))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(|err| IpcError::caused(format!("creating a listener on {name}"), err))?;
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
        // Blocking. A stale wake-up (samples already drained leave their events behind) ends
        // the first block at once and is consumed by it; the loop then looks again and
        // sleeps. Not draining first saves its syscalls on every wait where none is stale.
        // SAFETY: the descriptor belongs to the listener, which outlives this call.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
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
                let readable = match poll_readable(fd, left) {
                    Ok(r) => r,
                    // A signal (the stop request) interrupts the wait; the caller checks.
                    Err(err) if err.raw_os_error() == Some(libc::EINTR) => {
                        return Ok(Wait::TimedOut);
                    }
                    Err(err) => return Err(IpcError::because("ppoll on the listener", err)),
                };
                if readable {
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
                Err(err) => return Err(IpcError::caused("timed_wait", err)),
                Ok(_) => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_that_does_not_end_is_given_up_after_its_limit() {
        let (release, blocked) = std::sync::mpsc::channel::<()>();
        let given_up = within(std::time::Duration::from_millis(20), move || {
            // Blocks until the test lets it go (after the limit has passed).
            let _ = blocked.recv();
            1
        })
        .unwrap();
        assert_eq!(given_up, None);
        release.send(()).unwrap();
        let done = within(std::time::Duration::from_secs(60), || 2).unwrap();
        assert_eq!(done, Some(2));
    }
}
