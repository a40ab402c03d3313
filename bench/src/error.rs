//! Why a benchmark could not run or measure: one error type for the benchmarks, whose
//! variants name the flag, the file, the process or the sample that failed, with the cause
//! kept as the source.

use runtime::clock::UnknownStrategy;
use runtime::ipc::IpcError;
use runtime::monitor::BadCountsLine;
use runtime::scenario::ScenarioError;
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum BenchError {
    /// iceoryx2 (ours or raw) failed.
    Ipc(IpcError),
    /// This binary's own path is unknown (the benchmarks start its siblings).
    Own(std::io::Error),
    /// A command-line value is refused: the flag, what was given, and why.
    Flag {
        flag: &'static str,
        given: String,
        why: String,
    },
    /// `--strategy` names no wake-up strategy.
    Strategy(UnknownStrategy),
    /// The scenario file would not load.
    Scenario {
        path: PathBuf,
        source: ScenarioError,
    },
    /// The benchmark's changes to the scenario (its duration, its faults) are refused.
    Overrides(ScenarioError),
    /// The output folder (`--out`) cannot be made.
    Out {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A file could not be read or written.
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A `*_counts.csv` a process wrote is not what it writes.
    Counts {
        path: PathBuf,
        source: BadCountsLine,
    },
    /// A process (`what`) could not be started, or waited for.
    Start {
        what: String,
        source: std::io::Error,
    },
    /// A process (`what`) ended badly: its exit status and what it said on stderr.
    Ended {
        what: String,
        status: String,
        said: String,
    },
    /// Nothing came within the time it had.
    Silent { waited_for: Waited, within_s: u64 },
    /// A measuring thread panicked.
    Panicked(&'static str),
    /// Two histograms of different ranges.
    Histogram(hdrhistogram::errors::AdditionError),
    /// A run's report lacks a figure the benchmark needs (`what`: where it should be).
    NoFigure { what: String },
    /// cyclictest could not be run, or printed no histogram.
    Cyclictest(Cyclictest),
    /// Round `index` (from 1) of `what` failed.
    Round {
        what: &'static str,
        index: usize,
        source: Box<BenchError>,
    },
}

/// What a benchmark waited for in vain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Waited {
    /// The ping of a sequence number (the hop's peer).
    Ping(u64),
    /// The pong of a sequence number: the peer is gone.
    Pong(u64),
    /// The chain's estimate for a tick.
    Estimate(u64),
    /// The chain's torque for a tick, in lockstep: a peer is gone.
    Torque(u64),
    /// The chain's next joint state: the plant is gone.
    JointState,
    /// The chain's observer and controller to connect.
    Connection,
}

/// How cyclictest failed.
#[derive(Debug)]
pub enum Cyclictest {
    NotFound(std::io::Error),
    Failed { said: String },
    NoHistogram,
}

impl std::fmt::Display for BenchError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => e.fmt(f),
            Self::Own(e) => write!(f, "this binary's own path: {e}"),
            Self::Flag { flag, given, why } => write!(f, "{flag} {given}: {why}"),
            Self::Strategy(e) => write!(f, "--strategy: {e}"),
            Self::Scenario { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Overrides(e) => write!(f, "the benchmark's scenario: {e}"),
            Self::Out { path, source } => write!(f, "--out {}: {source}", path.display()),
            Self::File { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Counts { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Start { what, source } => write!(f, "starting {what}: {source}"),
            Self::Ended { what, status, said } if said.is_empty() => write!(f, "{what}: {status}"),
            Self::Ended { what, status, said } => write!(f, "{what}: {status}: {said}"),
            Self::Silent {
                waited_for,
                within_s,
            } => match waited_for {
                Waited::Ping(seq) => write!(f, "no ping {seq} within {within_s} s"),
                Waited::Pong(seq) => write!(f, "no pong {seq}: the peer is gone"),
                Waited::Estimate(k) => write!(f, "no estimate for tick {k} for {within_s} s"),
                Waited::Torque(k) => {
                    write!(
                        f,
                        "no torque for tick {k} within {within_s} s: a peer is gone"
                    )
                }
                Waited::JointState => {
                    write!(f, "no joint state for {within_s} s: the plant is gone")
                }
                Waited::Connection => write!(
                    f,
                    "the chain's observer and controller did not connect within {within_s} s"
                ),
            },
            Self::Panicked(what) => write!(f, "{what} panicked"),
            Self::Histogram(e) => write!(f, "adding histograms: {e:?}"),
            Self::NoFigure { what } => write!(f, "no {what}"),
            Self::Cyclictest(Cyclictest::NotFound(e)) => write!(
                f,
                "cyclictest not found ({e}); install it with `apt-get install rt-tests`, then run again"
            ),
            Self::Cyclictest(Cyclictest::Failed { said }) => write!(f, "cyclictest failed: {said}"),
            Self::Cyclictest(Cyclictest::NoHistogram) => {
                f.write_str("cyclictest printed no histogram")
            }
            Self::Round {
                what,
                index,
                source,
            } => write!(f, "{what} round {index}: {source}"),
        }
    }
}

impl std::error::Error for BenchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Ipc(e) => Some(e),
            Self::Strategy(e) => Some(e),
            Self::Scenario { source, .. } | Self::Overrides(source) => Some(source),
            Self::Out { source, .. }
            | Self::File { source, .. }
            | Self::Start { source, .. }
            | Self::Own(source) => Some(source),
            Self::Counts { source, .. } => Some(source),
            Self::Cyclictest(Cyclictest::NotFound(e)) => Some(e),
            Self::Round { source, .. } => Some(source.as_ref()),
            _ => None,
        }
    }
}

impl From<IpcError> for BenchError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

impl From<UnknownStrategy> for BenchError {
    fn from(e: UnknownStrategy) -> Self {
        Self::Strategy(e)
    }
}

impl From<hdrhistogram::errors::AdditionError> for BenchError {
    fn from(e: hdrhistogram::errors::AdditionError) -> Self {
        Self::Histogram(e)
    }
}

impl BenchError {
    /// `--out`'s folder could not be made.
    pub fn out(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Out {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A file's error.
    pub fn file(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::File {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A scenario file that would not load.
    pub fn scenario(path: &Path) -> impl FnOnce(ScenarioError) -> Self + '_ {
        move |source| Self::Scenario {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A process that could not be started.
    pub fn start(what: impl std::fmt::Display) -> impl FnOnce(std::io::Error) -> Self {
        move |source| Self::Start {
            what: what.to_string(),
            source,
        }
    }

    /// Round `index` (from 0) of `what`.
    pub fn round(what: &'static str, index: usize) -> impl FnOnce(Self) -> Self {
        move |e| Self::Round {
            what,
            index: index + 1,
            source: Box::new(e),
        }
    }
}

/// Writes `text` to `path`, the error naming it.
pub fn write(path: &Path, text: impl AsRef<[u8]>) -> Result<(), BenchError> {
    std::fs::write(path, text).map_err(BenchError::file(path))
}

/// Makes the output folder.
pub fn out_dir(out: &Path) -> Result<(), BenchError> {
    std::fs::create_dir_all(out).map_err(BenchError::out(out))
}
