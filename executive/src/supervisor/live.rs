//! `executive run --live [ADDR]`: the run log's standard channels, live, over the Foxglove
//! WebSocket protocol (`foxglove.websocket.v1`), so that Foxglove (Open connection → Foxglove
//! WebSocket) watches the run as it goes.
//!
//! The supervision loop offers each message as it derives it (already decimated, see
//! [`crate::viewer`]) into a bounded queue and never waits: when the queue is full the message
//! is dropped and counted. A thread of its own accepts viewers, advertises the channels, sends
//! each subscriber the messages of its channels (and, on subscribing, the newest message of a
//! latched channel: the robot, the static transforms) and reads their subscribe and
//! unsubscribe requests. A viewer whose socket does not take a message within
//! [`WRITE_TIMEOUT`] is disconnected, so a slow viewer costs the thread, never the loop; a
//! handshake gets [`HANDSHAKE_TIMEOUT`] in all; at most [`MAX_VIEWERS`] are served, each pinged
//! every second so that one gone without closing is found and dropped.

use super::metrics::{ListenError, Listening};
use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::time::Duration;
use tungstenite::{Message, WebSocket};

/// The subprotocol of the Foxglove WebSocket protocol, version 1.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages waiting for the thread at most; more are dropped.
const QUEUE: usize = 1024;
/// The longest a viewer's socket may take to accept a message.
const WRITE_TIMEOUT: Duration = Duration::from_millis(200);
/// The longest a viewer may take over its WebSocket handshake, in all.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(2);
/// Viewers served at once; more are turned away.
pub const MAX_VIEWERS: usize = 8;
/// How often each viewer is pinged (a viewer gone without closing is found by the write).
const PING_EVERY: Duration = Duration::from_secs(1);

/// A channel as the viewers are told of it.
#[derive(Clone, Debug)]
pub struct LiveChannel {
    pub topic: String,
    pub schema_name: String,
    pub schema: String,
    /// Its newest message is kept and sent to each new subscriber.
    pub latched: bool,
    /// The rate its messages come at (Hz), told to the viewers in the server info.
    pub rate_hz: f64,
}

struct Offer {
    channel: u32,
    stamp_ns: u64,
    payload: Vec<u8>,
}

/// The listener, bound before the run starts; [`LiveServer::start`] starts its thread.
pub struct LiveServer {
    listener: Option<TcpListener>,
    addr: SocketAddr,
    tx: Option<SyncSender<Offer>>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Where `--live` without an address serves: Foxglove's usual port on this host.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

impl LiveServer {
    /// Listens on `addr` (`HOST:PORT`; port 0 takes a free one).
    pub fn bind(addr: &str) -> Result<Self, ListenError> {
        let (listener, bound) = super::metrics::listen("--live", addr, DEFAULT_ADDR)?;
        Ok(Self {
            listener: Some(listener),
            addr: bound,
            tx: None,
            stop: Arc::new(AtomicBool::new(false)),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: None,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Starts serving `channels` (their ids are their indices) with `name` and `metadata` in
    /// the server info.
    pub fn start(
        &mut self,
        name: String,
        channels: Vec<LiveChannel>,
        metadata: Vec<(String, String)>,
    ) -> Result<(), ListenError> {
        let Some(listener) = self.listener.take() else {
            return Ok(());
        };
        let (tx, rx) = std::sync::mpsc::sync_channel(QUEUE);
        let stop = self.stop.clone();
        let info = server_info(&name, &channels, &metadata);
        let advertise = advertise(&channels);
        let latched: Vec<bool> = channels.iter().map(|c| c.latched).collect();
        self.thread = Some(
            std::thread::Builder::new()
                .name("live".into())
                .spawn(move || {
                    Serve {
                        listener,
                        rx,
                        stop,
                        info,
                        advertise,
                        latched,
                        newest: HashMap::new(),
                        viewers: vec![],
                    }
                    .run()
                })
                .map_err(|e| {
                    ListenError::new("--live", &self.addr.to_string(), Listening::Thread(e))
                })?,
        );
        self.tx = Some(tx);
        Ok(())
    }

    /// Offers a message of `channel` (never waits; a full queue drops it).
    pub fn offer(&self, channel: u32, stamp_ns: u64, payload: &[u8]) {
        let Some(tx) = &self.tx else { return };
        let o = Offer {
            channel,
            stamp_ns,
            payload: payload.to_vec(),
        };
        if let Err(TrySendError::Full(_)) = tx.try_send(o) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Messages dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn server_info(name: &str, channels: &[LiveChannel], meta: &[(String, String)]) -> String {
    let mut metadata = serde_json::Map::new();
    for (k, v) in meta {
        metadata.insert(k.clone(), v.clone().into());
    }
    for c in channels {
        metadata.insert(format!("rate_hz:{}", c.topic), c.rate_hz.to_string().into());
    }
    serde_json::json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "metadata": metadata,
        "sessionId": format!("{}", runtime::clock::now_ns()),
    })
    .to_string()
}

fn advertise(channels: &[LiveChannel]) -> String {
    let list: Vec<serde_json::Value> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| {
            serde_json::json!({
                "id": i,
                "topic": c.topic,
                "encoding": "cdr",
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": "ros2msg",
            })
        })
        .collect();
    serde_json::json!({"op": "advertise", "channels": list}).to_string()
}

/// A viewer's socket; reads during the handshake end at its deadline, however slowly the
/// request trickles in.
struct Conn {
    tcp: TcpStream,
    deadline: Option<std::time::Instant>,
}

impl std::io::Read for Conn {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if let Some(d) = self.deadline {
            let left = d.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            self.tcp.set_read_timeout(Some(left))?;
        }
        self.tcp.read(buf)
    }
}

impl std::io::Write for Conn {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.tcp.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.tcp.flush()
    }
}

/// One connected viewer: its socket and its subscriptions (channel → subscription id).
struct Viewer {
    ws: WebSocket<Conn>,
    subs: HashMap<u32, u32>,
}

struct Serve {
    listener: TcpListener,
    rx: Receiver<Offer>,
    stop: Arc<AtomicBool>,
    info: String,
    advertise: String,
    latched: Vec<bool>,
    /// The newest message of each latched channel: (stamp, payload).
    newest: HashMap<u32, (u64, Vec<u8>)>,
    viewers: Vec<Viewer>,
}

impl Serve {
    fn run(mut self) {
        let mut last_ping = std::time::Instant::now();
        while !self.stop.load(Ordering::Relaxed) {
            self.accept();
            if last_ping.elapsed() >= PING_EVERY {
                last_ping = std::time::Instant::now();
                self.viewers
                    .retain_mut(|v| v.ws.send(Message::Ping(Vec::new().into())).is_ok());
            }
            match self.rx.recv_timeout(Duration::from_millis(10)) {
                Ok(o) => {
                    self.send(&o);
                    while let Ok(o) = self.rx.try_recv() {
                        self.send(&o);
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                // The run is over.
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
            }
            self.read_requests();
        }
        for v in &mut self.viewers {
            let _ = v.ws.close(None);
            let _ = v.ws.flush();
        }
    }

    /// Takes the viewers waiting: the WebSocket handshake with the protocol's subprotocol,
    /// then the server info and the channels.
    fn accept(&mut self) {
        while let Ok((stream, _)) = self.listener.accept() {
            if self.viewers.len() >= MAX_VIEWERS {
                // Turned away: the socket closes as it drops.
                continue;
            }
            let _ = stream.set_nonblocking(false);
            let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
            let _ = stream.set_nodelay(true);
            let conn = Conn {
                tcp: stream,
                deadline: Some(std::time::Instant::now() + HANDSHAKE_TIMEOUT),
            };
            let answer =
                |req: &tungstenite::handshake::server::Request,
                 mut resp: tungstenite::handshake::server::Response| {
                    let offered = req
                        .headers()
                        .get_all("Sec-WebSocket-Protocol")
                        .iter()
                        .filter_map(|v| v.to_str().ok())
                        .flat_map(|v| v.split(',').map(str::trim))
                        .any(|p| p == SUBPROTOCOL);
                    if offered {
                        resp.headers_mut()
                            .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
                    }
                    Ok(resp)
                };
            let Ok(mut ws) = tungstenite::accept_hdr(conn, answer) else {
                continue;
            };
            // After the handshake, reads only look for what is there.
            ws.get_mut().deadline = None;
            let _ = ws
                .get_mut()
                .tcp
                .set_read_timeout(Some(Duration::from_micros(500)));
            let hello = ws
                .send(Message::text(self.info.clone()))
                .and_then(|()| ws.send(Message::text(self.advertise.clone())));
            if hello.is_ok() {
                self.viewers.push(Viewer {
                    ws,
                    subs: HashMap::new(),
                });
            }
        }
    }

    /// Sends `o` to every viewer subscribed to its channel; drops a viewer that fails.
    fn send(&mut self, offer: &Offer) {
        if self.latched.get(offer.channel as usize) == Some(&true) {
            self.newest
                .insert(offer.channel, (offer.stamp_ns, offer.payload.clone()));
        }
        self.viewers
            .retain_mut(|v| match v.subs.get(&offer.channel) {
                Some(&sub) => {
                    v.ws.send(Message::binary(data(sub, offer.stamp_ns, &offer.payload)))
                        .is_ok()
                }
                None => true,
            });
    }

    /// Subscribe and unsubscribe requests; a viewer that closed or broke is dropped.
    fn read_requests(&mut self) {
        let newest = &self.newest;
        self.viewers.retain_mut(|v| {
            loop {
                match v.ws.read() {
                    Ok(Message::Text(t)) => {
                        for (channel, sub) in requests(&t, &mut v.subs) {
                            if let Some((stamp, payload)) = newest.get(&channel)
                                && v.ws
                                    .send(Message::binary(data(sub, *stamp, payload)))
                                    .is_err()
                            {
                                return false;
                            }
                        }
                    }
                    Ok(Message::Close(_)) => return false,
                    Ok(_) => {}
                    Err(tungstenite::Error::Io(e))
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        return true;
                    }
                    Err(_) => return false,
                }
            }
        });
    }
}

/// Applies a viewer's JSON request to its subscriptions; returns the new (channel,
/// subscription) pairs. Anything else is ignored, as the protocol allows.
fn requests(text: &str, subs: &mut HashMap<u32, u32>) -> Vec<(u32, u32)> {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return vec![];
    };
    let mut added = vec![];
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                if let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                    subs.insert(ch as u32, id as u32);
                    added.push((ch as u32, id as u32));
                }
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                if let Some(id) = id.as_u64() {
                    subs.retain(|_, s| u64::from(*s) != id);
                }
            }
        }
        _ => {}
    }
    added
}

/// A Message Data frame: opcode 1, the subscription id, the timestamp, the payload.
fn data(sub: u32, stamp_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::with_capacity(13 + payload.len());
    b.push(1);
    b.extend_from_slice(&sub.to_le_bytes());
    b.extend_from_slice(&stamp_ns.to_le_bytes());
    b.extend_from_slice(payload);
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscriptions_follow_the_requests() {
        let mut subs = HashMap::new();
        let added = requests(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2},{"id":8,"channelId":0}]}"#,
            &mut subs,
        );
        assert_eq!(added, vec![(2, 7), (0, 8)]);
        requests(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &mut subs);
        assert_eq!(subs, HashMap::from([(0, 8)]));
        assert!(requests("not json", &mut subs).is_empty());
    }

    #[test]
    fn a_data_frame_is_opcode_subscription_time_payload() {
        let d = data(0x0102_0304, 5, b"xy");
        assert_eq!(d, [1, 4, 3, 2, 1, 5, 0, 0, 0, 0, 0, 0, 0, b'x', b'y']);
    }
}
