//! `bench hop`: the one-way latency between two processes through the executive's
//! publish/notify/wait/receive path, against a minimal ping-pong written directly on
//! iceoryx2's API with the same strategy, payload and pinning. One-way = round trip / 2, as
//! iceoryx2's own benchmark counts it, but as a histogram instead of a mean.

use crate::error::{BenchError, Waited};
use crate::raw;
use crate::stats::{self, Comparison, Percentiles};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use runtime::clock::{self, Strategy};
use runtime::driver::Mode;
use runtime::ipc::{Publisher, RunId, Subscriber, Wait};
use serde_json::{Value, json};
use std::fmt::Debug;
use std::path::Path;
use std::process::Command;

/// A fixed-size payload: a sequence number, then padding to the size.
pub trait Blob: Debug + Copy + ZeroCopySend + runtime::contract::Stamped + 'static {
    fn with_seq(seq: u64) -> Self;
    fn seq(&self) -> u64;
}

macro_rules! blob {
    ($name:ident, $bytes:expr, $tn:literal) => {
        #[derive(Debug, Clone, Copy, ZeroCopySend)]
        #[repr(C)]
        #[type_name($tn)]
        pub struct $name {
            pub seq: u64,
            pub pad: [u8; $bytes - 8],
        }
        impl Blob for $name {
            fn with_seq(seq: u64) -> Self {
                Self {
                    seq,
                    pad: [0; $bytes - 8],
                }
            }
            fn seq(&self) -> u64 {
                self.seq
            }
        }
        // The blob numbers itself (`seq`); nothing to stamp.
        impl runtime::contract::Stamped for $name {
            fn stamp(&mut self, _: u64) {}
        }
    };
}

blob!(Blob64, 64, "vfx::bench::Blob64::v1");
blob!(Blob1k, 1024, "vfx::bench::Blob1k::v1");
blob!(Blob16k, 16384, "vfx::bench::Blob16k::v1");

/// The payload sizes measured; a request is rounded up to the next one.
pub const SIZES: [usize; 3] = [64, 1024, 16384];

pub fn payload_size(bytes: usize) -> Result<usize, BenchError> {
    SIZES
        .iter()
        .copied()
        .find(|&s| s >= bytes)
        .ok_or_else(|| BenchError::Flag {
            flag: "--payload",
            given: bytes.to_string(),
            why: format!("must be at most {} bytes", SIZES[SIZES.len() - 1]),
        })
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Impl {
    /// runtime::ipc: Publisher::publish (loan, write, send, notify), Subscriber::wait_until.
    Ours,
    /// iceoryx2 directly.
    Raw,
}

const BUFFER: usize = 4;
const WARMUP: u64 = 1000;

/// Both ends of one implementation: send a value, wait for one.
trait End<T: Blob> {
    fn send(&mut self, v: &T) -> Result<(), BenchError>;
    /// Waits for the sample with `seq` (older ones are dropped) until `until_ns`.
    fn recv(&mut self, seq: u64, until_ns: u64) -> Result<bool, BenchError>;
}

struct OursEnd<T: Blob> {
    tx: Publisher<T>,
    rx: Subscriber<T>,
    strategy: Strategy,
}

impl<T: Blob> End<T> for OursEnd<T> {
    fn send(&mut self, v: &T) -> Result<(), BenchError> {
        Ok(self.tx.publish(v)?)
    }
    fn recv(&mut self, seq: u64, until_ns: u64) -> Result<bool, BenchError> {
        loop {
            while let Some(got) = self.rx.receive_with(|s| s.seq())? {
                if got == seq {
                    return Ok(true);
                }
            }
            if self.rx.wait_until(self.strategy, until_ns)? == Wait::TimedOut {
                return Ok(false);
            }
        }
    }
}

struct RawEnd<T: Blob> {
    tx: raw::Out<T>,
    rx: raw::In<T>,
    strategy: Strategy,
}

impl<T: Blob> End<T> for RawEnd<T> {
    fn send(&mut self, v: &T) -> Result<(), BenchError> {
        self.tx.send(*v)
    }
    fn recv(&mut self, seq: u64, until_ns: u64) -> Result<bool, BenchError> {
        let got = self.rx.wait_for(self.strategy, until_ns, false, |s| {
            (s.seq() == seq).then_some(())
        })?;
        Ok(got.is_some())
    }
}

fn ours_end<T: Blob>(
    run: &RunId,
    me: &str,
    tx: &str,
    rx: &str,
    strategy: Strategy,
) -> Result<(Node<ipc::Service>, OursEnd<T>), BenchError> {
    let node = runtime::ipc::node(run, me)?;
    let tx = Publisher::<T>::create_sized(&node, tx, BUFFER)?;
    let rx = Subscriber::<T>::create_sized(&node, rx, BUFFER, BUFFER)?;
    Ok((node, OursEnd { tx, rx, strategy }))
}

fn raw_end<T: Blob>(
    run: &RunId,
    me: &str,
    tx: &str,
    rx: &str,
    strategy: Strategy,
) -> Result<(Node<ipc::Service>, RawEnd<T>), BenchError> {
    let node = runtime::ipc::node(run, me)?;
    let end = RawEnd {
        tx: raw::out(&node, tx, 1)?,
        rx: raw::input(&node, rx, 1)?,
        strategy,
    };
    Ok((node, end))
}

fn services(imp: Impl) -> (&'static str, &'static str) {
    match imp {
        Impl::Ours => ("hop/ours/ping", "hop/ours/pong"),
        Impl::Raw => ("hop/raw/ping", "hop/raw/pong"),
    }
}

/// The pong side (a child process): echoes every ping until the last.
pub fn peer(
    run: &RunId,
    imp: Impl,
    strategy: Strategy,
    payload: usize,
    n: u64,
    cpu: Option<usize>,
    priority: u8,
) -> Result<(), BenchError> {
    for w in raw::set_up(Mode::Realtime, cpu, priority) {
        eprintln!("bench hop peer: warning: {w}");
    }
    match payload {
        64 => peer_t::<Blob64>(run, imp, strategy, n),
        1024 => peer_t::<Blob1k>(run, imp, strategy, n),
        _ => peer_t::<Blob16k>(run, imp, strategy, n),
    }
}

fn peer_t<T: Blob>(run: &RunId, imp: Impl, strategy: Strategy, n: u64) -> Result<(), BenchError> {
    let (ping, pong) = services(imp);
    let (_node, mut end): (_, Box<dyn End<T>>) = match imp {
        Impl::Ours => {
            let (n, e) = ours_end::<T>(run, "pong", pong, ping, strategy)?;
            (n, Box::new(e))
        }
        Impl::Raw => {
            let (n, e) = raw_end::<T>(run, "pong", pong, ping, strategy)?;
            (n, Box::new(e))
        }
    };
    // Warm-up pings repeat until answered; then one pong per ping.
    for seq in 0..WARMUP + n {
        if !end.recv(seq, clock::now_ns() + 20_000_000_000)? {
            return Err(BenchError::Silent {
                waited_for: Waited::Ping(seq),
                within_s: 20,
            });
        }
        end.send(&T::with_seq(seq))?;
    }
    Ok(())
}

/// The ping side: `n` measured round trips after the warm-up; returns one-way latencies.
fn ping<T: Blob>(
    run: &RunId,
    imp: Impl,
    strategy: Strategy,
    n: u64,
) -> Result<Histogram<u64>, BenchError> {
    let (ping, pong) = services(imp);
    let (_node, mut end): (_, Box<dyn End<T>>) = match imp {
        Impl::Ours => {
            let (n, e) = ours_end::<T>(run, "ping", ping, pong, strategy)?;
            (n, Box::new(e))
        }
        Impl::Raw => {
            let (n, e) = raw_end::<T>(run, "ping", ping, pong, strategy)?;
            (n, Box::new(e))
        }
    };
    let mut h = stats::histogram();
    let start = clock::now_ns();
    for seq in 0..WARMUP + n {
        loop {
            let t0 = clock::now_ns();
            end.send(&T::with_seq(seq))?;
            // Until the peer is connected a ping may be lost: resend after 10 ms.
            if end.recv(seq, t0 + 10_000_000)? {
                if seq >= WARMUP {
                    h.saturating_record(((clock::now_ns() - t0) / 2).max(1));
                }
                break;
            }
            if seq > WARMUP || clock::now_ns() - start > 20_000_000_000 {
                return Err(BenchError::Silent {
                    waited_for: Waited::Pong(seq),
                    within_s: 0,
                });
            }
        }
    }
    Ok(h)
}

pub struct HopOpts {
    pub strategy: Strategy,
    pub payload: usize,
    pub samples: u64,
    pub cpus: (Option<usize>, Option<usize>),
    pub priority: u8,
}

/// Runs one implementation: spawns the peer (this binary, `hop-peer`), pings it.
pub fn measure(opts: &HopOpts, imp: Impl) -> Result<Histogram<u64>, BenchError> {
    let run = RunId::fresh();
    let exe = std::env::current_exe().map_err(BenchError::Own)?;
    let mut cmd = Command::new(exe);
    cmd.arg("hop-peer")
        .args([
            "--run-id",
            run.as_str(),
            "--impl",
            if imp == Impl::Ours { "ours" } else { "raw" },
        ])
        .args([
            "--strategy",
            &opts.strategy.to_string(),
            "--payload",
            &opts.payload.to_string(),
            "--samples",
            &opts.samples.to_string(),
        ])
        .args(["--priority", &opts.priority.to_string()]);
    if let Some(c) = opts.cpus.1 {
        cmd.args(["--cpu", &c.to_string()]);
    }
    let mut child = cmd.spawn().map_err(BenchError::start("the peer"))?;
    let result = std::thread::scope(|sc| {
        sc.spawn(|| {
            for w in raw::set_up(Mode::Realtime, opts.cpus.0, opts.priority) {
                eprintln!("bench hop: warning: {w}");
            }
            match opts.payload {
                64 => ping::<Blob64>(&run, imp, opts.strategy, opts.samples),
                1024 => ping::<Blob1k>(&run, imp, opts.strategy, opts.samples),
                _ => ping::<Blob16k>(&run, imp, opts.strategy, opts.samples),
            }
        })
        .join()
        .unwrap_or_else(|_| Err(BenchError::Panicked("the ping thread")))
    });
    if result.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().map_err(BenchError::start("the peer"))?;
    run.remove_files();
    let h = result?;
    if !status.success() {
        return Err(BenchError::Ended {
            what: "the peer".into(),
            status: status.to_string(),
            said: String::new(),
        });
    }
    Ok(h)
}

pub fn run(opts: &HopOpts, out: &Path) -> Result<Value, BenchError> {
    crate::error::out_dir(out)?;
    let ours = measure(opts, Impl::Ours)?;
    let raw = measure(opts, Impl::Raw)?;
    let tag = format!("hop_{}_{}", opts.strategy, opts.payload);
    stats::write_hgrm(out, &format!("{tag}_ours"), &ours)?;
    stats::write_hgrm(out, &format!("{tag}_raw"), &raw)?;
    crate::error::write(
        &out.join(format!("{tag}.svg")),
        stats::percentile_svg(
            &format!(
                "One-way hop, {} strategy, {} B",
                opts.strategy, opts.payload
            ),
            &[("ours (runtime::ipc)", &ours), ("raw iceoryx2", &raw)],
        ),
    )?;
    let cmp = Comparison {
        name: format!("hop {} {} B", opts.strategy, opts.payload),
        ours: Percentiles::of(&ours),
        limit: Percentiles::of(&raw),
        limit_name: "raw iceoryx2".into(),
    };
    let summary = json!({
        "benchmark": "hop",
        "strategy": opts.strategy.to_string(),
        "payload_bytes": opts.payload,
        "samples": opts.samples,
        "cpus": [opts.cpus.0, opts.cpus.1],
        "priority": opts.priority,
        "one_way": cmp.json(),
    });
    stats::write_json(&out.join(format!("{tag}.json")), &summary)?;
    print!("{}", stats::table(&[cmp]));
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_sizes_round_up() {
        assert_eq!(payload_size(1).unwrap(), 64);
        assert_eq!(payload_size(64).unwrap(), 64);
        assert_eq!(payload_size(65).unwrap(), 1024);
        assert_eq!(payload_size(16384).unwrap(), 16384);
        let e = payload_size(16385).unwrap_err();
        assert!(
            matches!(
                e,
                BenchError::Flag {
                    flag: "--payload",
                    ..
                }
            ),
            "{e}"
        );
        assert_eq!(std::mem::size_of::<Blob1k>(), 1024);
        assert_eq!(std::mem::size_of::<Blob16k>(), 16384);
    }
}
