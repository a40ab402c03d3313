//! `executive run --metrics ADDR`: the run's figures in Prometheus' text format over HTTP,
//! for dashboards. The supervision loop renders the text every [`EVERY_NS`] from what it has
//! recorded; a thread of its own answers the scrapes with the newest text, one connection at
//! a time, so a slow or absent scraper costs the loop nothing (it never waits for the
//! thread: it swaps the text under a lock the thread holds only to clone it).

use crate::report::figures::{RunFigures, number};
use runtime::monitor::Path;
use std::fmt::Write as _;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often the supervision loop renders the text: ten times a second.
pub const EVERY_NS: u64 = 100_000_000;

/// The longest a scraper may take to send its whole request, and to read the answer.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(2);

/// The quantiles every path is exported at.
pub const QUANTILES: [f64; 4] = [0.5, 0.9, 0.99, 0.999];

/// The HTTP end: a listener and the thread that answers on it.
pub struct MetricsServer {
    addr: SocketAddr,
    text: Arc<Mutex<String>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MetricsServer {
    /// Listens on `addr` (`HOST:PORT`; port 0 takes a free one, see [`MetricsServer::addr`]).
    pub fn bind(addr: &str) -> Result<Self, ListenError> {
        let (listener, bound) = listen("--metrics", addr, "127.0.0.1:9184")?;
        let text = Arc::new(Mutex::new(String::from("# the run has not started yet\n")));
        let stop = Arc::new(AtomicBool::new(false));
        let (t, s) = (text.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("metrics".into())
            .spawn(move || serve(&listener, &t, &s))
            .map_err(|e| ListenError::new("--metrics", addr, Listening::Thread(e)))?;
        Ok(Self {
            addr: bound,
            text,
            stop,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Replaces the text the scrapes get.
    pub fn publish(&self, text: String) {
        // A poisoned lock (the thread panicked while cloning) still holds a valid String.
        let mut t = self.text.lock().unwrap_or_else(|p| p.into_inner());
        *t = text;
    }
}

impl Drop for MetricsServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A nonblocking listener on `addr`, the value of command-line flag `flag` (errors name both;
/// `example` shows the form); and the address it got (port 0 takes a free one).
pub fn listen(
    flag: &'static str,
    addr: &str,
    example: &'static str,
) -> Result<(TcpListener, SocketAddr), ListenError> {
    use std::net::ToSocketAddrs;
    let not = || ListenError::new(flag, addr, Listening::NotAnAddress { example });
    let parsed = addr
        .to_socket_addrs()
        .map_err(|_| not())?
        .next()
        .ok_or_else(not)?;
    let failed = |e| ListenError::new(flag, addr, Listening::Listen(e));
    let listener = TcpListener::bind(parsed).map_err(failed)?;
    let bound = listener.local_addr().map_err(failed)?;
    listener.set_nonblocking(true).map_err(failed)?;
    Ok((listener, bound))
}

/// Why a server of the run (`--metrics`, `--live`) could not listen.
#[derive(Debug)]
pub struct ListenError {
    /// The command-line flag the address came with.
    pub flag: &'static str,
    pub addr: String,
    pub why: Listening,
}

/// What went wrong with a server's address.
#[derive(Debug)]
pub enum Listening {
    /// Not `HOST:PORT`; `example` shows the form.
    NotAnAddress { example: &'static str },
    /// The socket could not be bound or set up.
    Listen(std::io::Error),
    /// The server's thread could not be started.
    Thread(std::io::Error),
}

impl ListenError {
    pub fn new(flag: &'static str, addr: &str, why: Listening) -> Self {
        Self {
            flag,
            addr: addr.to_string(),
            why,
        }
    }
}

impl std::fmt::Display for ListenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (flag, addr) = (self.flag, &self.addr);
        match &self.why {
            Listening::NotAnAddress { example } => write!(
                f,
                "{flag} `{addr}`: not an address (HOST:PORT, e.g. {example})"
            ),
            Listening::Listen(e) => write!(f, "{flag} {addr}: cannot listen: {e}"),
            Listening::Thread(e) => write!(f, "{flag} {addr}: cannot start its thread: {e}"),
        }
    }
}

impl std::error::Error for ListenError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.why {
            Listening::NotAnAddress { .. } => None,
            Listening::Listen(e) | Listening::Thread(e) => Some(e),
        }
    }
}

/// Accepts until told to stop; looks for a connection every 10 ms.
fn serve(listener: &TcpListener, text: &Mutex<String>, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let body = text.lock().unwrap_or_else(|p| p.into_inner()).clone();
                // A client that goes away or sends garbage is its own problem.
                let _ = answer(stream, &body);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

/// Reads one request and answers it: the text for `GET /metrics` (or `/`), 404 for other
/// paths, 405 for other methods.
fn answer(mut stream: TcpStream, body: &str) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(CLIENT_TIMEOUT))?;
    stream.set_write_timeout(Some(CLIENT_TIMEOUT))?;
    let mut req = Vec::with_capacity(1024);
    let mut buf = [0u8; 1024];
    // However slowly the request trickles in, it gets CLIENT_TIMEOUT in all.
    let deadline = std::time::Instant::now() + CLIENT_TIMEOUT;
    while !req.windows(4).any(|w| w == b"\r\n\r\n") && req.len() < 16 * 1024 {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        stream.set_read_timeout(Some(left))?;
        let n = stream.read(&mut buf)?;
        if n == 0 {
            break;
        }
        req.extend_from_slice(&buf[..n]);
    }
    let line = String::from_utf8_lossy(&req);
    let mut words = line.lines().next().unwrap_or("").split_whitespace();
    let (method, target) = (words.next().unwrap_or(""), words.next().unwrap_or(""));
    let path = target.split('?').next().unwrap_or("");
    let (status, kind, content) = match (method, path) {
        ("GET" | "HEAD", "/metrics" | "/") => {
            ("200 OK", "text/plain; version=0.0.4; charset=utf-8", body)
        }
        ("GET" | "HEAD", _) => ("404 Not Found", "text/plain", "only /metrics is served\n"),
        _ => ("405 Method Not Allowed", "text/plain", "GET /metrics\n"),
    };
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        content.len()
    );
    stream.write_all(head.as_bytes())?;
    if method != "HEAD" {
        stream.write_all(content.as_bytes())?;
    }
    stream.flush()
}

/// What the text is made of, as the supervision loop has it.
pub struct Snapshot<'a> {
    pub run_id: &'a str,
    pub mode: &'a str,
    pub scenario: &'a str,
    /// The run's figures so far (the same value report.json and report.txt render).
    pub figures: RunFigures,
    /// Restarts of plant, observer and controller.
    pub restarts: [u32; 3],
    /// Per topic: its service name, samples recorded, samples numbered but never recorded.
    pub topics: Vec<(&'a str, u64, u64)>,
    pub paths: Vec<&'a Path>,
}

/// Prometheus' text exposition format (version 0.0.4) of `s`.
pub fn render(snapshot: &Snapshot<'_>) -> String {
    let mut o = String::with_capacity(4096);
    let _ = writeln!(
        o,
        "# HELP vfx_run_info The run: its id, mode and scenario (always 1).\n# TYPE vfx_run_info gauge\nvfx_run_info{{run_id=\"{}\",mode=\"{}\",scenario=\"{}\"}} 1",
        escape(snapshot.run_id),
        escape(snapshot.mode),
        escape(snapshot.scenario)
    );
    snapshot.figures.prometheus(&mut o);
    counters(&mut o, snapshot);
    paths(&mut o, snapshot);
    o
}

/// Restarts per process, samples recorded and lost per topic.
fn counters(out: &mut String, snapshot: &Snapshot<'_>) {
    let _ = writeln!(
        out,
        "# HELP vfx_restarts_total Restarts of each process by the executive.\n# TYPE vfx_restarts_total counter"
    );
    for (who, r) in ["plant", "observer", "controller"]
        .iter()
        .zip(snapshot.restarts)
    {
        let _ = writeln!(out, "vfx_restarts_total{{process=\"{who}\"}} {r}");
    }
    for (name, help, col) in [
        (
            "vfx_samples_recorded_total",
            "Samples the executive recorded, per topic.",
            0,
        ),
        (
            "vfx_samples_lost_total",
            "Samples a publisher numbered that the recording never got, per topic.",
            1,
        ),
    ] {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} counter");
        for (topic, recorded, lost) in &snapshot.topics {
            let v = if col == 0 { recorded } else { lost };
            let _ = writeln!(out, "{name}{{topic=\"{}\"}} {v}", escape(topic));
        }
    }
}

/// Each timed path: a summary of its latencies, its largest, misses and deadline.
fn paths(out: &mut String, snapshot: &Snapshot<'_>) {
    let _ = writeln!(
        out,
        "# HELP vfx_path_latency_seconds Latency of each timed path, from the recorded samples' stamps.\n# TYPE vfx_path_latency_seconds summary"
    );
    for p in &snapshot.paths {
        let l = escape(&p.name);
        for q in QUANTILES {
            let _ = writeln!(
                out,
                "vfx_path_latency_seconds{{path=\"{l}\",quantile=\"{q}\"}} {}",
                if p.samples() == 0 {
                    "NaN".to_string()
                } else {
                    number(p.quantile(q) as f64 / 1e9)
                }
            );
        }
        let _ = writeln!(
            out,
            "vfx_path_latency_seconds_sum{{path=\"{l}\"}} {}\nvfx_path_latency_seconds_count{{path=\"{l}\"}} {}",
            number(p.mean_ns() * p.samples() as f64 / 1e9),
            p.samples()
        );
    }
    for (name, kind, help) in [
        (
            "vfx_path_max_seconds",
            "gauge",
            "The largest latency of each timed path so far.",
        ),
        (
            "vfx_path_misses_total",
            "counter",
            "Latencies over the path's deadline.",
        ),
        (
            "vfx_path_deadline_seconds",
            "gauge",
            "The path's deadline (paths without one are measured, not enforced).",
        ),
    ] {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for p in &snapshot.paths {
            let v = match name {
                "vfx_path_max_seconds" => Some(number(p.max() as f64 / 1e9)),
                "vfx_path_misses_total" => Some(p.misses.to_string()),
                _ => p.deadline_ns.map(|d| number(d as f64 / 1e9)),
            };
            if let Some(v) = v {
                let _ = writeln!(out, "{name}{{path=\"{}\"}} {v}", escape(&p.name));
            }
        }
    }
}

/// A label value: backslash, double quote and line feed escaped.
fn escape(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::monitor::PathId;

    fn snapshot<'a>(paths: Vec<&'a Path>) -> Snapshot<'a> {
        Snapshot {
            run_id: "r1",
            mode: "realtime",
            scenario: "a \"quoted\" \\ name",
            figures: RunFigures {
                tick: 1500,
                ticks_planned: 3000,
                simulated_s: 1.5,
                torque_misses: 4,
                safe_stop_entered: true,
                ..RunFigures::default()
            },
            restarts: [0, 1, 2],
            topics: vec![("vfx/joint_state", 1501, 0), ("vfx/pose_estimate", 1490, 3)],
            paths,
        }
    }

    #[test]
    fn every_family_is_declared_once_before_its_samples() {
        let mut p = Path::new(PathId::StateToTorquePublished, Some(900_000));
        for v in [10_000, 20_000, 1_000_000] {
            p.record(v);
        }
        let text = render(&snapshot(vec![&p]));
        let mut declared = vec![];
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("# TYPE ") {
                let name = rest.split(' ').next().unwrap().to_string();
                assert!(!declared.contains(&name), "{name} declared twice");
                declared.push(name);
            } else if !line.starts_with('#') {
                let name = line.split(['{', ' ']).next().unwrap();
                let base = name
                    .strip_suffix("_sum")
                    .or(name.strip_suffix("_count"))
                    .unwrap_or(name);
                assert_eq!(declared.last().map(String::as_str), Some(base), "{line}");
            }
        }
        assert!(
            text.contains("scenario=\"a \\\"quoted\\\" \\\\ name\""),
            "{text}"
        );
        assert!(text.contains("vfx_path_misses_total{path=\"state_to_torque_published\"} 1"));
        assert!(text.contains("vfx_restarts_total{process=\"controller\"} 2"));
        assert!(text.contains("vfx_samples_lost_total{topic=\"vfx/pose_estimate\"} 3"));
        assert!(
            text.contains("vfx_path_latency_seconds_count{path=\"state_to_torque_published\"} 3")
        );
    }

    #[test]
    fn a_scrape_gets_the_newest_text_and_other_paths_do_not() {
        let m = MetricsServer::bind("127.0.0.1:0").unwrap();
        m.publish("vfx_tick 7\n".into());
        let get = |target: &str| {
            let mut s = TcpStream::connect(m.addr()).unwrap();
            write!(s, "GET {target} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
            let mut r = String::new();
            s.read_to_string(&mut r).unwrap();
            r
        };
        let ok = get("/metrics");
        assert!(ok.starts_with("HTTP/1.1 200 OK\r\n"), "{ok}");
        assert!(ok.ends_with("\r\n\r\nvfx_tick 7\n"), "{ok}");
        m.publish("vfx_tick 8\n".into());
        assert!(get("/metrics?x=1").ends_with("vfx_tick 8\n"));
        assert!(get("/other").starts_with("HTTP/1.1 404"));
    }

    #[test]
    fn a_bad_address_is_named() {
        let e = MetricsServer::bind("localhost").err().unwrap();
        assert!(matches!(e.why, Listening::NotAnAddress { .. }), "{e}");
        assert!(e.to_string().contains("--metrics `localhost`"), "{e}");
    }
}
