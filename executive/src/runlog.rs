//! The run log: every sample of every topic, written to an MCAP file that Foxglove opens.
//!
//! Each sample type has a ROS 2 message schema (`ros2msg`) and travels as CDR (little-endian,
//! XCDR1). The samples are `#[repr(C)]` with natural alignment and no padding, which is exactly
//! CDR's layout after its 4-byte encapsulation header, so a message is that header followed by
//! the sample's bytes. [`check_layout`] proves this field by field for every type: the CDR
//! offset computed from the schema equals the field's `offset_of!`, with no padding in between.
//!
//! The writer is not on the 1 kHz path: the executive's supervision loop drains the
//! subscribers and writes here. Chunks are written whole as they fill and at least twice a
//! second, and [`RunLog::finish`] writes the summary and footer (on the end of a run, on Ctrl-C
//! and after any node was killed).

use core::mem::{offset_of, size_of};
use runtime::contract::{
    CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, services,
};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// The run log's chunk size (bytes): a chunk is built in memory and written whole.
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// One field of a sample: its schema name, its ROS 2 type and its byte offset in the sample.
#[derive(Clone, Copy, Debug)]
pub struct Field {
    pub name: &'static str,
    pub ty: &'static str,
    pub offset: usize,
}

/// A sample type that the run log writes.
pub trait Logged: Copy {
    /// The iceoryx2 service (and, with a leading `/`, the MCAP topic).
    const SERVICE: &'static str;
    /// The ROS 2 type name, `package/msg/Name`.
    const SCHEMA: &'static str;
    fn fields() -> Vec<Field>;
    /// The sample's sequence number and CLOCK_MONOTONIC publish time.
    fn seq(&self) -> u64;
    fn publish_ns(&self) -> u64;
    /// Which publisher of a topic with several (each numbers its own samples).
    fn source(&self) -> u32;
    /// The publisher's number of this sample, from 0; it starts again when the publisher is
    /// restarted.
    fn number(&self) -> u64;
}

macro_rules! logged {
    // One publisher at a time, numbering its samples in `sample`.
    ($t:ty, $service:expr, $schema:literal, { $($field:ident : $ty:literal),* $(,)? }) => {
        logged!($t, $service, $schema, { $($field: $ty),* }, |_x: &$t| 0, |x: &$t| x.sample);
    };
    ($t:ty, $service:expr, $schema:literal, { $($field:ident : $ty:literal),* $(,)? },
     $source:expr, $number:expr) => {
        impl Logged for $t {
            const SERVICE: &'static str = $service;
            const SCHEMA: &'static str = $schema;
            fn fields() -> Vec<Field> {
                vec![$(Field {
                    // ROS 2 field names may not start with an underscore.
                    name: stringify!($field).trim_start_matches('_'),
                    ty: $ty,
                    offset: offset_of!($t, $field),
                }),*]
            }
            fn seq(&self) -> u64 {
                self.seq
            }
            fn publish_ns(&self) -> u64 {
                self.publish_ns
            }
            fn source(&self) -> u32 {
                ($source)(self)
            }
            fn number(&self) -> u64 {
                ($number)(self)
            }
        }
    };
}

logged!(JointState, services::JOINT_STATE, "vfx_msgs/msg/JointState", {
    seq: "uint64", publish_ns: "uint64", t_ns: "uint64",
    q: "float64[7]", qd: "float64[7]", applied: "float64[7]",
    flags: "uint32", n: "uint32", sample: "uint64",
});
logged!(CameraFrame, services::CAMERA_FRAME, "vfx_msgs/msg/CameraFrame", {
    seq: "uint64", publish_ns: "uint64", capture_tick: "uint64", capture_ns: "uint64",
    n: "uint32", _reserved: "uint32", visibility: "uint8[16]", features: "float64[32]",
    sample: "uint64",
});
logged!(PoseEstimate, services::POSE_ESTIMATE, "vfx_msgs/msg/PoseEstimate", {
    seq: "uint64", publish_ns: "uint64", p: "float64[3]", r: "float64[9]", u_e: "float64[6]",
    frame_seq: "int64", frame_capture_ns: "uint64", frames_accepted: "uint64",
    frames_rejected: "uint64", vision_age_ns: "uint64", vision: "uint32",
    reinitialisations: "uint32", sample: "uint64",
});
logged!(TorqueCommand, services::TORQUE_COMMAND, "vfx_msgs/msg/TorqueCommand", {
    seq: "uint64", publish_ns: "uint64", tau: "float64[7]", mode: "uint32", n: "uint32",
    sample: "uint64",
});
logged!(ControllerTelemetry, services::CONTROLLER_TELEMETRY, "vfx_msgs/msg/ControllerTelemetry", {
    seq: "uint64", publish_ns: "uint64", u_c: "float64[6]", e_c: "float64[6]", xi: "float64[7]",
    qd_r: "float64[7]", qdd_r: "float64[7]", u_s: "float64[84]", theta_hat: "float64[84]",
    jacobian_condition: "float64",
    latency_ns: "uint64", compute_ns: "uint64", mode: "uint32", saturated: "uint32",
    sample: "uint64",
});
logged!(GroundTruth, services::GROUND_TRUTH, "vfx_msgs/msg/GroundTruth", {
    seq: "uint64", publish_ns: "uint64", p_co: "float64[3]", r_co: "float64[9]",
    p_wc: "float64[3]", r_wc: "float64[9]", sample: "uint64",
});
logged!(RunControl, services::RUN_CONTROL, "vfx_msgs/msg/RunControl", {
    seq: "uint64", publish_ns: "uint64", command: "uint32", _reserved: "uint32", start_ns: "uint64",
}, |_x: &RunControl| 0, |x: &RunControl| x.seq.saturating_sub(1));
logged!(NodeStatus, services::NODE_STATUS, "vfx_msgs/msg/NodeStatus", {
    seq: "uint64", publish_ns: "uint64", role: "uint32", state: "uint32", tick: "uint64",
    misses: "uint64", pid: "uint32", contract_version: "uint32",
}, |x: &NodeStatus| x.role, |x: &NodeStatus| x.seq.saturating_sub(1));

/// Size of one element of a ROS 2 primitive (and its CDR alignment), and the array length.
fn primitive(ty: &str) -> Option<(usize, usize)> {
    let (base, n) = match ty.split_once('[') {
        Some((b, rest)) => (b, rest.strip_suffix(']')?.parse().ok()?),
        None => (ty, 1),
    };
    let size = match base {
        "uint8" | "int8" => 1,
        "uint32" | "int32" | "float32" => 4,
        "uint64" | "int64" | "float64" => 8,
        _ => return None,
    };
    Some((size, n))
}

/// The `ros2msg` schema text of a sample type.
pub fn schema_text<T: Logged>() -> String {
    T::fields()
        .iter()
        .map(|f| format!("{} {}\n", f.ty, f.name))
        .collect()
}

/// Checks that the CDR layout of `T`'s schema is its memory layout: every field at the offset
/// CDR puts it, no padding before or after any field.
pub fn check_layout<T: Logged>() -> Result<(), LayoutError> {
    let mut at = 0usize;
    for f in T::fields() {
        let (size, n) = primitive(f.ty).ok_or(LayoutError::UnknownType {
            schema: T::SCHEMA,
            field: f,
        })?;
        let cdr = at.div_ceil(size) * size;
        if cdr != f.offset || cdr != at {
            return Err(LayoutError::Misplaced {
                schema: T::SCHEMA,
                field: f,
                cdr,
                previous_end: at,
            });
        }
        at = cdr + size * n;
    }
    if at != size_of::<T>() {
        return Err(LayoutError::Size {
            schema: T::SCHEMA,
            fields_end: at,
            size: size_of::<T>(),
        });
    }
    Ok(())
}

/// Why a sample's schema is not its memory layout.
#[derive(Debug)]
pub enum LayoutError {
    /// A field's type is not a ROS 2 primitive the log knows.
    UnknownType { schema: &'static str, field: Field },
    /// A field is not where CDR puts it (padding before it, or a wrong offset).
    Misplaced {
        schema: &'static str,
        field: Field,
        cdr: usize,
        previous_end: usize,
    },
    /// The fields do not fill the sample (padding at its end).
    Size {
        schema: &'static str,
        fields_end: usize,
        size: usize,
    },
}

impl std::fmt::Display for LayoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownType { schema, field } => {
                write!(f, "{schema}: field `{}`: type `{}`", field.name, field.ty)
            }
            Self::Misplaced {
                schema,
                field,
                cdr,
                previous_end,
            } => write!(
                f,
                "{schema}: field `{}` is at {} in memory, CDR puts it at {cdr} (previous field ends at {previous_end})",
                field.name, field.offset
            ),
            Self::Size {
                schema,
                fields_end,
                size,
            } => write!(
                f,
                "{schema}: the fields end at {fields_end}, the sample is {size} bytes"
            ),
        }
    }
}

impl std::error::Error for LayoutError {}

/// Why the run log could not be begun or grown.
#[derive(Debug)]
pub enum RunLogError {
    /// A sample's schema is not its memory layout.
    Layout(LayoutError),
    /// A file of the log could not be created or begun (its metadata, attachments, channels).
    File {
        path: std::path::PathBuf,
        source: mcap::McapError,
    },
    /// A channel could not be added to the open file.
    Channel {
        topic: String,
        source: mcap::McapError,
    },
}

impl std::fmt::Display for RunLogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Layout(e) => e.fmt(f),
            Self::File { path, source } => write!(f, "{}: {}", path.display(), describe(source)),
            Self::Channel { topic, source } => {
                write!(f, "run log, {topic}: {}", describe(source))
            }
        }
    }
}

impl std::error::Error for RunLogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Layout(e) => Some(e),
            Self::File { source, .. } | Self::Channel { source, .. } => Some(source),
        }
    }
}

impl From<LayoutError> for RunLogError {
    fn from(e: LayoutError) -> Self {
        Self::Layout(e)
    }
}

/// CDR's encapsulation header for this machine's byte order (CDR_LE or CDR_BE).
pub const CDR_HEADER: [u8; 4] = if cfg!(target_endian = "little") {
    [0, 1, 0, 0]
} else {
    [0, 0, 0, 0]
};

/// Counts of one topic as the recorder saw them.
#[derive(Clone, Debug, Default)]
pub struct TopicCount {
    pub topic: &'static str,
    pub recorded: u64,
    /// Sample numbers never recorded: gaps, and numbers below an incarnation's first recorded.
    pub missing: u64,
    /// A number not above the previous one of the same publisher: it started again.
    pub restarts: u64,
    /// Per publisher ([`Logged::source`]): the last number, the samples its earlier
    /// incarnations numbered, and its share of `missing`.
    streams: Vec<(u32, u64, u64, u64)>,
}

impl TopicCount {
    /// Counts sample `n` of publisher `source`.
    pub fn count(&mut self, source: u32, n: u64) {
        self.recorded += 1;
        let gap = match self.streams.iter_mut().find(|(s, ..)| *s == source) {
            None => {
                self.streams.push((source, n, 0, n));
                n
            }
            Some((_, last, before, missing)) => {
                let gap = if n <= *last {
                    self.restarts += 1;
                    *before += *last + 1;
                    n
                } else {
                    n - *last - 1
                };
                *last = n;
                *missing += gap;
                gap
            }
        };
        self.missing += gap;
    }

    /// Samples the publishers numbered, as far as the log shows: every incarnation up to its
    /// highest recorded number.
    pub fn numbered(&self) -> u64 {
        self.streams
            .iter()
            .map(|(_, last, b, _)| b + last + 1)
            .sum()
    }

    /// What the current (last) incarnation of publisher `source` numbered.
    pub fn numbered_by_last(&self, source: u32) -> u64 {
        self.streams
            .iter()
            .find(|(s, ..)| *s == source)
            .map_or(0, |(_, last, ..)| last + 1)
    }

    /// The numbers of publisher `source` never recorded (its share of `missing`).
    pub fn missing_of(&self, source: u32) -> u64 {
        self.streams
            .iter()
            .find(|(s, ..)| *s == source)
            .map_or(0, |(.., m)| *m)
    }
}

/// A channel of the log, for [`RunLog::write`].
#[derive(Clone, Copy, Debug)]
pub struct Channel(usize);

/// A writer that knows how many bytes went through it (the size of the current log file).
pub struct Counting {
    inner: BufWriter<File>,
    written: std::rc::Rc<std::cell::Cell<u64>>,
}

impl std::io::Write for Counting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.written.set(self.written.get() + n as u64);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl std::io::Seek for Counting {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        if pos == std::io::SeekFrom::Current(0) {
            return Ok(self.written.get());
        }
        let at = self.inner.seek(pos)?;
        self.written.set(at);
        Ok(at)
    }
}

/// How the run log is split.
#[derive(Clone, Copy, Debug)]
pub struct Split {
    /// A file is closed (summary and footer) and the next one begun past this many bytes.
    pub file_bytes: u64,
    /// Keep only the newest this many files (0: all).
    pub keep_files: u32,
}

/// A channel's schema and topic, to add again to each new file.
struct ChannelDef {
    schema: &'static str,
    text: String,
    topic: String,
    /// The iceoryx2 service it records; for a derived channel, the one it is derived from.
    service: &'static str,
}

/// A channel derived from the recorded samples for viewers (`sensor_msgs/JointState`, the
/// transforms, the robot description), encoded by its writer: see [`RunLog::derived_channel`].
#[derive(Clone, Copy, Debug)]
pub struct Derived(usize);

/// How the run log ended.
#[derive(Debug, Default)]
pub struct LogEnd {
    pub topics: Vec<TopicCount>,
    /// The first write error of the run, with the errno's name.
    pub error: Option<String>,
    /// The files kept, oldest first.
    pub files: Vec<std::path::PathBuf>,
    /// Older files removed to keep [`Split::keep_files`].
    pub removed: u64,
}

/// The MCAP writer of a run: `run.mcap`, then `run.1.mcap`, `run.2.mcap`, ... each a complete
/// MCAP file with the schemas, the metadata and the scenario.
pub struct RunLog {
    file: LogFile,
    defs: Vec<ChannelDef>,
    derived: Vec<ChannelDef>,
    /// Messages every file begins with (the robot description, the static transforms).
    latched: Vec<(Derived, Vec<u8>)>,
    /// Messages written to each derived channel.
    pub derived_written: Vec<u64>,
    pub topics: Vec<TopicCount>,
    buf: Vec<u8>,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC at creation: MCAP times are wall-clock nanoseconds.
    offset_ns: i128,
    error: Option<String>,
    first: std::path::PathBuf,
    metadata: BTreeMap<String, String>,
    attachments: Vec<Attachment>,
    split: Split,
    index: u32,
    files: std::collections::VecDeque<std::path::PathBuf>,
    removed: u64,
}

fn realtime_minus_monotonic() -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    let real = ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128;
    real - runtime::clock::now_ns() as i128
}

/// One file of the log: its writer, the bytes written to it, and its channel ids.
struct LogFile {
    writer: mcap::Writer<Counting>,
    written: std::rc::Rc<std::cell::Cell<u64>>,
    ids: Vec<u16>,
    derived_ids: Vec<u16>,
}

/// A file attached to every file of the log: its name, media type and text.
pub type Attachment = (String, String, String);

/// Opens one file of the log with its metadata, attachments and channels.
fn open_file(
    path: &Path,
    metadata: &BTreeMap<String, String>,
    attachments: &[Attachment],
    offset_ns: i128,
    defs: &[ChannelDef],
    derived: &[ChannelDef],
) -> Result<LogFile, RunLogError> {
    let at = |source: mcap::McapError| RunLogError::File {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(path).map_err(|e| at(mcap::McapError::Io(e)))?;
    let written = std::rc::Rc::new(std::cell::Cell::new(0));
    let mut writer = mcap::WriteOptions::new()
        .compression(None)
        .profile("ros2")
        .library(concat!("vfx executive ", env!("CARGO_PKG_VERSION")))
        .chunk_size(Some(CHUNK_BYTES))
        // Each chunk is built in memory and written whole: the file only ever ends at a
        // record boundary, so even if the executive is killed outright, a streaming reader
        // gets every chunk written so far.
        .disable_seeking(true)
        .create(Counting {
            inner: BufWriter::with_capacity(1 << 20, file),
            written: written.clone(),
        })
        .map_err(at)?;
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "run".into(),
            metadata: metadata.clone(),
        })
        .map_err(at)?;
    for (name, media_type, text) in attachments {
        let t = (runtime::clock::now_ns() as i128 + offset_ns).max(0) as u64;
        writer
            .attach(&mcap::Attachment {
                log_time: t,
                create_time: t,
                name: name.clone(),
                media_type: media_type.clone(),
                data: std::borrow::Cow::Borrowed(text.as_bytes()),
            })
            .map_err(at)?;
    }
    let mut ids = vec![];
    for d in defs {
        ids.push(add_channel(&mut writer, d).map_err(at)?);
    }
    let mut derived_ids = vec![];
    for d in derived {
        derived_ids.push(add_channel(&mut writer, d).map_err(at)?);
    }
    Ok(LogFile {
        writer,
        written,
        ids,
        derived_ids,
    })
}

fn add_channel(
    writer: &mut mcap::Writer<Counting>,
    channel: &ChannelDef,
) -> Result<u16, mcap::McapError> {
    let schema = writer.add_schema(channel.schema, "ros2msg", channel.text.as_bytes())?;
    let mut meta = BTreeMap::new();
    meta.insert("iceoryx2_service".to_string(), channel.service.to_string());
    writer.add_channel(schema, &channel.topic, "cdr", &meta)
}

impl RunLog {
    /// Creates `path` (the first file). `metadata` goes into a `run` metadata record, the
    /// attachments (the scenario as `scenario.toml`, the robot as `robot.urdf`) into
    /// attachments; both are in every file.
    pub fn create(
        path: &Path,
        metadata: &BTreeMap<String, String>,
        attachments: Vec<Attachment>,
        split: Split,
    ) -> Result<Self, RunLogError> {
        let offset_ns = realtime_minus_monotonic();
        let file = open_file(path, metadata, &attachments, offset_ns, &[], &[])?;
        Ok(Self {
            file,
            defs: vec![],
            derived: vec![],
            latched: vec![],
            derived_written: vec![],
            topics: vec![],
            buf: Vec::with_capacity(4096),
            offset_ns,
            error: None,
            first: path.to_path_buf(),
            metadata: metadata.clone(),
            attachments,
            split,
            index: 0,
            files: std::collections::VecDeque::from([path.to_path_buf()]),
            removed: 0,
        })
    }

    /// The name of file `index`: `run.mcap`, `run.1.mcap`, ...
    pub fn file_name(first: &Path, index: u32) -> std::path::PathBuf {
        if index == 0 {
            return first.to_path_buf();
        }
        let stem = first
            .file_stem()
            .map_or("run".into(), |s| s.to_string_lossy());
        first.with_file_name(format!("{stem}.{index}.mcap"))
    }

    /// Closes the current file and begins the next; removes the oldest beyond `keep_files`.
    fn rotate(&mut self) {
        let next = Self::file_name(&self.first, self.index + 1);
        let opened = open_file(
            &next,
            &self.metadata,
            &self.attachments,
            self.offset_ns,
            &self.defs,
            &self.derived,
        );
        let file = match opened {
            Ok(x) => x,
            Err(e) => {
                self.error.get_or_insert(e.to_string());
                return;
            }
        };
        let old = std::mem::replace(&mut self.file, file);
        if let Some(e) = close(old.writer) {
            self.error.get_or_insert(e);
        }
        self.index += 1;
        self.files.push_back(next);
        // Each file stands alone: it begins with the latched messages again.
        let latched = std::mem::take(&mut self.latched);
        let now = runtime::clock::now_ns();
        for (channel, payload) in &latched {
            self.write_derived(*channel, 0, now, now, payload);
        }
        self.latched = latched;
        let keep = self.split.keep_files as usize;
        while keep > 0 && self.files.len() > keep {
            if let Some(oldest) = self.files.pop_front() {
                let _ = std::fs::remove_file(oldest);
                self.removed += 1;
            }
        }
    }

    /// A channel of `T`'s schema under `topic`, outside the publishers' count: samples of
    /// `T`'s topic that are not the ones counted under it (another publisher's commands on
    /// run_control), written with [`RunLog::write_side`].
    pub fn side_channel<T: Logged>(&mut self, topic: &str) -> Result<Derived, RunLogError> {
        check_layout::<T>()?;
        let text = schema_text::<T>();
        self.derived_channel(topic, T::SCHEMA, &text, T::SERVICE)
    }

    /// Writes `x` on a side channel (not counted as the topic's).
    pub fn write_side<T: Logged>(&mut self, channel: Derived, x: &T, recv_ns: u64) {
        let mut payload = CDR_HEADER.to_vec();
        // SAFETY: as in `write`: `check_layout` (run when the channel was added) proved that
        // `T` has no padding, so all of its bytes are initialised.
        payload.extend_from_slice(unsafe {
            std::slice::from_raw_parts((x as *const T).cast::<u8>(), size_of::<T>())
        });
        self.write_derived(channel, x.seq(), recv_ns, x.publish_ns(), &payload);
    }

    /// Adds the schema and channel of `T`.
    pub fn channel<T: Logged>(&mut self) -> Result<Channel, RunLogError> {
        check_layout::<T>()?;
        let def = ChannelDef {
            schema: T::SCHEMA,
            text: schema_text::<T>(),
            topic: format!("/{}", T::SERVICE),
            service: T::SERVICE,
        };
        let id =
            add_channel(&mut self.file.writer, &def).map_err(|source| RunLogError::Channel {
                topic: T::SERVICE.to_string(),
                source,
            })?;
        self.defs.push(def);
        self.file.ids.push(id);
        self.topics.push(TopicCount {
            topic: T::SERVICE,
            ..Default::default()
        });
        Ok(Channel(self.file.ids.len() - 1))
    }

    /// A channel derived from the samples, with its schema (`ros2msg` text) and CDR messages
    /// its writer encodes; `from` is the service it is derived from.
    pub fn derived_channel(
        &mut self,
        topic: &str,
        schema: &'static str,
        text: &str,
        from: &'static str,
    ) -> Result<Derived, RunLogError> {
        let def = ChannelDef {
            schema,
            text: text.to_string(),
            topic: topic.to_string(),
            service: from,
        };
        let id =
            add_channel(&mut self.file.writer, &def).map_err(|source| RunLogError::Channel {
                topic: topic.to_string(),
                source,
            })?;
        self.derived.push(def);
        self.file.derived_ids.push(id);
        self.derived_written.push(0);
        Ok(Derived(self.derived.len() - 1))
    }

    /// Writes one derived message (CDR, with its encapsulation header) whose source sample
    /// was received at `recv_ns` and published at `publish_ns` (CLOCK_MONOTONIC).
    pub fn write_derived(
        &mut self,
        channel: Derived,
        sequence: u64,
        recv_ns: u64,
        publish_ns: u64,
        payload: &[u8],
    ) {
        self.derived_written[channel.0] += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.file.derived_ids[channel.0],
            sequence: sequence as u32,
            log_time: self.wall(recv_ns),
            publish_time: self.wall(publish_ns),
        };
        if let Err(e) = self.file.writer.write_to_known_channel(&header, payload) {
            self.error.get_or_insert_with(|| describe(&e));
        }
        if self.file.written.get() >= self.split.file_bytes && self.error.is_none() {
            self.rotate();
        }
    }

    /// Writes `payload` now and again at the start of every later file (a message a viewer
    /// needs whichever file it opens: the robot description, the static transforms).
    pub fn latch(&mut self, channel: Derived, payload: Vec<u8>) {
        let now = runtime::clock::now_ns();
        self.write_derived(channel, 0, now, now, &payload);
        self.latched.push((channel, payload));
    }

    /// CLOCK_MONOTONIC nanoseconds as the log's wall-clock nanoseconds.
    pub fn wall(&self, mono_ns: u64) -> u64 {
        (mono_ns as i128 + self.offset_ns).max(0) as u64
    }

    /// Writes one sample received at `recv_ns` (CLOCK_MONOTONIC). The first write error is
    /// kept (see [`RunLog::error`]); the counts go on.
    pub fn write<T: Logged>(&mut self, channel: Channel, x: &T, recv_ns: u64) {
        self.topics[channel.0].count(x.source(), x.number());
        let s = x.seq();
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_HEADER);
        // SAFETY: `check_layout` (run when the channel was added) proved that every byte of
        // `T` belongs to a field: there is no padding, so all of them are initialised.
        let bytes =
            unsafe { std::slice::from_raw_parts((x as *const T).cast::<u8>(), size_of::<T>()) };
        self.buf.extend_from_slice(bytes);
        let header = mcap::records::MessageHeader {
            channel_id: self.file.ids[channel.0],
            sequence: s as u32,
            log_time: self.wall(recv_ns),
            publish_time: self.wall(x.publish_ns()),
        };
        if let Err(e) = self.file.writer.write_to_known_channel(&header, &self.buf) {
            self.error.get_or_insert_with(|| describe(&e));
        }
        if self.file.written.get() >= self.split.file_bytes && self.error.is_none() {
            self.rotate();
        }
    }

    /// Ends the current chunk and writes it out (the supervision loop calls it twice a second,
    /// which bounds what a SIGKILL of the executive can cost the log).
    pub fn flush(&mut self) {
        if let Err(e) = self.file.writer.flush() {
            self.error.get_or_insert_with(|| describe(&e));
        }
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Writes the summary and the footer of the current file and flushes it. The counts come
    /// back whatever happened; the error is the first one of the run (a later "write after a
    /// failed write" would only hide it).
    pub fn finish(mut self) -> LogEnd {
        let closing = close(self.file.writer);
        let mut error = self.error.take();
        if let Some(e) = closing {
            error.get_or_insert(e);
        }
        LogEnd {
            topics: std::mem::take(&mut self.topics),
            error: error.map(|e| format!("run log: {e}")),
            files: self.files.into_iter().collect(),
            removed: self.removed,
        }
    }
}

/// Writes a file's summary and footer and flushes it; the first error, in words.
fn close(mut w: mcap::Writer<Counting>) -> Option<String> {
    let finishing = w.finish().err().map(|e| describe(&e));
    let flushed = std::io::Write::flush(&mut w.into_inner()).err();
    finishing.or_else(|| flushed.map(|e| describe_io(&e)))
}

/// Bytes an MCAP message takes besides its sample: the record (opcode, length, channel,
/// sequence, two times), the CDR header, and its message-index entry.
pub const MESSAGE_OVERHEAD: usize = 1 + 8 + 2 + 4 + 8 + 8 + 4 + 16;

/// What the run log takes per tick of a run with a camera at `camera_rate_hz`, from the
/// samples' sizes: five topics every tick, the camera's frames, three 10 Hz heartbeats, and
/// a little for the chunks' own records.
pub fn bytes_per_tick(camera_rate_hz: f64, period_s: f64) -> f64 {
    let every_tick = [
        size_of::<JointState>(),
        size_of::<GroundTruth>(),
        size_of::<PoseEstimate>(),
        size_of::<TorqueCommand>(),
        size_of::<ControllerTelemetry>(),
    ]
    .iter()
    .map(|n| (n + MESSAGE_OVERHEAD) as f64)
    .sum::<f64>();
    let frames = camera_rate_hz * period_s * (size_of::<CameraFrame>() + MESSAGE_OVERHEAD) as f64;
    let status = 30.0 * period_s * (size_of::<NodeStatus>() + MESSAGE_OVERHEAD) as f64;
    (every_tick + frames + status) * 1.002
}

/// An MCAP error with the errno's name when the cause is the file system (`ENOSPC`, ...).
fn describe(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => describe_io(io),
        e => e.to_string(),
    }
}

/// An I/O error with the errno's name, e.g. "No space left on device (ENOSPC)".
pub fn describe_io(e: &std::io::Error) -> String {
    let name = match e.raw_os_error() {
        Some(libc::ENOSPC) => "ENOSPC",
        Some(libc::EDQUOT) => "EDQUOT",
        Some(libc::EFBIG) => "EFBIG",
        Some(libc::EIO) => "EIO",
        Some(libc::EROFS) => "EROFS",
        Some(libc::EACCES) => "EACCES",
        Some(libc::EPERM) => "EPERM",
        Some(libc::ENOENT) => "ENOENT",
        _ => return e.to_string(),
    };
    let text = e.to_string();
    let text = text.split(" (os error").next().unwrap_or(&text);
    format!("{text} ({name})")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sample_has_the_cdr_layout_of_its_schema() {
        check_layout::<JointState>().unwrap();
        check_layout::<CameraFrame>().unwrap();
        check_layout::<PoseEstimate>().unwrap();
        check_layout::<TorqueCommand>().unwrap();
        check_layout::<ControllerTelemetry>().unwrap();
        check_layout::<GroundTruth>().unwrap();
        check_layout::<RunControl>().unwrap();
        check_layout::<NodeStatus>().unwrap();
    }

    #[derive(Clone, Copy)]
    #[repr(C)]
    struct Padded {
        seq: u64,
        publish_ns: u64,
        a: u32,
        b: f64,
    }
    logged!(Padded, "vfx/test", "vfx_msgs/msg/Padded", {
        seq: "uint64", publish_ns: "uint64", a: "uint32", b: "float64",
    }, |_x: &Padded| 0, |x: &Padded| x.seq);

    #[derive(Clone, Copy)]
    #[repr(C)]
    struct Mistyped {
        seq: u64,
        publish_ns: u64,
        a: [f64; 3],
    }
    logged!(Mistyped, "vfx/test", "vfx_msgs/msg/Mistyped", {
        seq: "uint64", publish_ns: "uint64", a: "float64[2]",
    }, |_x: &Mistyped| 0, |x: &Mistyped| x.seq);

    #[test]
    fn padding_or_a_wrong_array_length_is_found() {
        let e = check_layout::<Padded>().unwrap_err();
        assert!(
            matches!(e, LayoutError::Misplaced { field, .. } if field.name == "b"),
            "{e}"
        );
        assert!(e.to_string().contains("field `b`"), "{e}");
        let e = check_layout::<Mistyped>().unwrap_err();
        assert!(
            matches!(
                e,
                LayoutError::Size {
                    fields_end: 32,
                    size: 40,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("end at 32, the sample is 40"), "{e}");
    }

    #[test]
    fn numbering_finds_gaps_a_late_start_and_a_restart() {
        let mut c = TopicCount::default();
        for n in [0, 1, 2, 4, 5] {
            c.count(0, n);
        }
        assert_eq!((c.recorded, c.missing, c.numbered()), (5, 1, 6));
        // A restarted publisher: numbers from 0 again, its first one lost.
        for n in [1, 2, 3] {
            c.count(0, n);
        }
        assert_eq!((c.restarts, c.missing, c.numbered()), (1, 2, 10));
        assert_eq!(c.numbered_by_last(0), 4);
        // A second publisher starting late.
        c.count(7, 3);
        assert_eq!((c.missing, c.numbered(), c.recorded), (5, 14, 9));
        assert_eq!(c.numbered() - c.missing, c.recorded);
    }

    #[test]
    fn schema_names_have_no_leading_underscore() {
        let t = schema_text::<TorqueCommand>();
        assert!(t.ends_with("uint32 mode\nuint32 n\nuint64 sample\n"), "{t}");
        let t = schema_text::<CameraFrame>();
        assert!(t.contains("\nuint32 reserved\n"), "{t}");
        assert_eq!(t.lines().count(), 9);
    }
}
