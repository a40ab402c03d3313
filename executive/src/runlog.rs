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

use crate::contract::{
    CameraFrame, ControllerTelemetry, GroundTruth, JointState, NodeStatus, PoseEstimate,
    RunControl, TorqueCommand, services,
};
use core::mem::{offset_of, size_of};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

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
    q: "float64[6]", qd: "float64[6]", applied: "float64[6]",
    flags: "uint32", _reserved: "uint32", sample: "uint64",
});
logged!(CameraFrame, services::CAMERA_FRAME, "vfx_msgs/msg/CameraFrame", {
    seq: "uint64", publish_ns: "uint64", capture_tick: "uint64", capture_ns: "uint64",
    n: "uint32", _reserved: "uint32", visibility: "uint8[16]", features: "float64[32]",
    sample: "uint64",
});
logged!(PoseEstimate, services::POSE_ESTIMATE, "vfx_msgs/msg/PoseEstimate", {
    seq: "uint64", publish_ns: "uint64", p: "float64[3]", r: "float64[9]", u_e: "float64[6]",
    frame_seq: "int64", frame_capture_ns: "uint64", frames_accepted: "uint64",
    frames_rejected: "uint64", sample: "uint64",
});
logged!(TorqueCommand, services::TORQUE_COMMAND, "vfx_msgs/msg/TorqueCommand", {
    seq: "uint64", publish_ns: "uint64", tau: "float64[6]", mode: "uint32", _reserved: "uint32",
    sample: "uint64",
});
logged!(ControllerTelemetry, services::CONTROLLER_TELEMETRY, "vfx_msgs/msg/ControllerTelemetry", {
    seq: "uint64", publish_ns: "uint64", u_c: "float64[6]", e_c: "float64[6]", xi: "float64[6]",
    qd_r: "float64[6]", qdd_r: "float64[6]", u_s: "float64[72]", jacobian_condition: "float64",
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
pub fn check_layout<T: Logged>() -> Result<(), String> {
    let mut at = 0usize;
    for f in T::fields() {
        let (size, n) = primitive(f.ty)
            .ok_or_else(|| format!("{}: field `{}`: type `{}`", T::SCHEMA, f.name, f.ty))?;
        let cdr = at.div_ceil(size) * size;
        if cdr != f.offset || cdr != at {
            return Err(format!(
                "{}: field `{}` is at {} in memory, CDR puts it at {cdr} (previous field ends at {at})",
                T::SCHEMA,
                f.name,
                f.offset
            ));
        }
        at = cdr + size * n;
    }
    if at != size_of::<T>() {
        return Err(format!(
            "{}: the fields end at {at}, the sample is {} bytes",
            T::SCHEMA,
            size_of::<T>()
        ));
    }
    Ok(())
}

/// CDR's encapsulation header for this machine's byte order (CDR_LE or CDR_BE).
const CDR_HEADER: [u8; 4] = if cfg!(target_endian = "little") {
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
    /// Per publisher ([`Logged::source`]): the last number, and the samples its earlier
    /// incarnations numbered.
    streams: Vec<(u32, u64, u64)>,
}

impl TopicCount {
    /// Counts sample `n` of publisher `source`.
    pub fn count(&mut self, source: u32, n: u64) {
        self.recorded += 1;
        match self.streams.iter_mut().find(|(s, _, _)| *s == source) {
            None => {
                self.missing += n;
                self.streams.push((source, n, 0));
            }
            Some((_, last, before)) => {
                if n <= *last {
                    self.restarts += 1;
                    *before += *last + 1;
                    self.missing += n;
                } else {
                    self.missing += n - *last - 1;
                }
                *last = n;
            }
        }
    }

    /// Samples the publishers numbered, as far as the log shows: every incarnation up to its
    /// highest recorded number.
    pub fn numbered(&self) -> u64 {
        self.streams.iter().map(|(_, last, b)| b + last + 1).sum()
    }

    /// What the current (last) incarnation of publisher `source` numbered.
    pub fn numbered_by_last(&self, source: u32) -> u64 {
        self.streams
            .iter()
            .find(|(s, _, _)| *s == source)
            .map_or(0, |(_, last, _)| last + 1)
    }
}

/// A channel of the log, for [`RunLog::write`].
#[derive(Clone, Copy, Debug)]
pub struct Channel(usize);

/// The MCAP writer of a run.
pub struct RunLog {
    writer: mcap::Writer<BufWriter<File>>,
    ids: Vec<u16>,
    pub topics: Vec<TopicCount>,
    buf: Vec<u8>,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC at creation: MCAP times are wall-clock nanoseconds.
    offset_ns: i128,
    error: Option<String>,
}

fn realtime_minus_monotonic() -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    let real = ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128;
    real - crate::clock::now_ns() as i128
}

impl RunLog {
    /// Creates `path`. `metadata` goes into a `run` metadata record; the scenario text, if
    /// given, into an attachment `scenario.toml`.
    pub fn create(
        path: &Path,
        metadata: &BTreeMap<String, String>,
        scenario: Option<&str>,
    ) -> Result<Self, String> {
        let file = File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("ros2")
            .library(concat!("vfx executive ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(256 * 1024))
            // Each chunk is built in memory and written whole: the file only ever ends at a
            // record boundary, so even if the executive is killed outright, a streaming reader
            // gets every chunk written so far.
            .disable_seeking(true)
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let offset_ns = realtime_minus_monotonic();
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "run".into(),
                metadata: metadata.clone(),
            })
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if let Some(text) = scenario {
            let t = (crate::clock::now_ns() as i128 + offset_ns).max(0) as u64;
            writer
                .attach(&mcap::Attachment {
                    log_time: t,
                    create_time: t,
                    name: "scenario.toml".into(),
                    media_type: "application/toml".into(),
                    data: std::borrow::Cow::Borrowed(text.as_bytes()),
                })
                .map_err(|e| format!("{}: {e}", path.display()))?;
        }
        Ok(Self {
            writer,
            ids: vec![],
            topics: vec![],
            buf: Vec::with_capacity(4096),
            offset_ns,
            error: None,
        })
    }

    /// Adds the schema and channel of `T`.
    pub fn channel<T: Logged>(&mut self) -> Result<Channel, String> {
        check_layout::<T>()?;
        let err = |e: mcap::McapError| format!("run log, {}: {e}", T::SERVICE);
        let schema = self
            .writer
            .add_schema(T::SCHEMA, "ros2msg", schema_text::<T>().as_bytes())
            .map_err(err)?;
        let mut meta = BTreeMap::new();
        meta.insert("iceoryx2_service".to_string(), T::SERVICE.to_string());
        let topic = format!("/{}", T::SERVICE);
        let id = self
            .writer
            .add_channel(schema, &topic, "cdr", &meta)
            .map_err(err)?;
        self.ids.push(id);
        self.topics.push(TopicCount {
            topic: T::SERVICE,
            ..Default::default()
        });
        Ok(Channel(self.ids.len() - 1))
    }

    fn wall(&self, mono_ns: u64) -> u64 {
        (mono_ns as i128 + self.offset_ns).max(0) as u64
    }

    /// Writes one sample received at `recv_ns` (CLOCK_MONOTONIC). The first write error is
    /// kept (see [`RunLog::error`]); the counts go on.
    pub fn write<T: Logged>(&mut self, ch: Channel, x: &T, recv_ns: u64) {
        self.topics[ch.0].count(x.source(), x.number());
        let s = x.seq();
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_HEADER);
        // SAFETY: `check_layout` (run when the channel was added) proved that every byte of
        // `T` belongs to a field: there is no padding, so all of them are initialised.
        let bytes =
            unsafe { std::slice::from_raw_parts((x as *const T).cast::<u8>(), size_of::<T>()) };
        self.buf.extend_from_slice(bytes);
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[ch.0],
            sequence: s as u32,
            log_time: self.wall(recv_ns),
            publish_time: self.wall(x.publish_ns()),
        };
        if let Err(e) = self.writer.write_to_known_channel(&header, &self.buf) {
            self.error.get_or_insert_with(|| describe(&e));
        }
    }

    /// Ends the current chunk and writes it out (the supervision loop calls it twice a second,
    /// which bounds what a SIGKILL of the executive can cost the log).
    pub fn flush(&mut self) {
        if let Err(e) = self.writer.flush() {
            self.error.get_or_insert_with(|| describe(&e));
        }
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Writes the summary and the footer and flushes the file. The counts come back
    /// whatever happened; the error is the first one of the run (a later "write after a
    /// failed write" would only hide it).
    pub fn finish(mut self) -> (Vec<TopicCount>, Option<String>) {
        let finishing = self.writer.finish().err().map(|e| describe(&e));
        let mut error = self.error.take().or(finishing);
        let topics = std::mem::take(&mut self.topics);
        if let Err(e) = std::io::Write::flush(&mut self.writer.into_inner()) {
            error.get_or_insert_with(|| describe_io(&e));
        }
        (topics, error.map(|e| format!("run log: {e}")))
    }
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
        assert!(e.contains("field `b`"), "{e}");
        let e = check_layout::<Mistyped>().unwrap_err();
        assert!(e.contains("end at 32, the sample is 40"), "{e}");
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
        let t = schema_text::<JointState>();
        assert!(
            t.ends_with("uint32 flags\nuint32 reserved\nuint64 sample\n"),
            "{t}"
        );
        assert_eq!(t.lines().count(), 9);
    }
}
