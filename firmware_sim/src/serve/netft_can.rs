//! The emulated load cell in the ATI Net F/T CAN layout (docs/hardware.md §4),
//! served as a socketcand TCP server on 127.0.0.1 so that python-can's stock
//! `socketcand` interface reads it across processes (docs/hardware.md §7).
//!
//! A 1-byte request `0x02` on the base ID answers the two "short" frames
//! base+5 (Fx, Tx, Fy, Ty) and base+6 (Fz, Tz, status, sample#); `0x04`
//! biases. Frame layout: `psg_io::sources::netft_can`.
//!
//! Handshake gotcha: python-can reads `< hi >` and each `< ok >` with one
//! 256-byte `recv` that must match exactly, so each goes out alone and only
//! after the client's previous message arrived; frames only follow requests.
use std::io::{self, ErrorKind, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use psg_io::sources::netft_can::{
    encode_short, NetFtSample, NetFtScale, REQUEST_BIAS, REQUEST_SHORT, STATUS_RANGE_EXCEEDED,
};
use serde::{Deserialize, Serialize};

use super::socketcand::{format_frame, parse_client_message, ClientMessage, MessageSplitter};
use crate::plant::{RigSnapshot, SharedSnapshot};

/// socketcand's registered TCP port.
pub const SOCKETCAND_PORT: u16 = 29536;

/// Settings of the emulated Net F/T CAN box behind socketcand.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetFtCanConfig {
    /// TCP port on 127.0.0.1; 0 picks a free one (socketcand's own is 29536).
    pub port: u16,
    /// The bus name clients `open` (python-can's `channel`).
    pub bus: String,
    /// The box's base CAN ID (its DIP switches); standard 11-bit.
    pub base_id: u32,
    /// Counts per newton of the 16-bit values.
    pub counts_per_force: f64,
    /// Counts per newton-metre of the 16-bit values.
    pub counts_per_torque: f64,
}

impl Default for NetFtCanConfig {
    fn default() -> Self {
        let scale = NetFtScale::default();
        NetFtCanConfig {
            port: SOCKETCAND_PORT,
            bus: "can0".into(),
            base_id: 0x100,
            counts_per_force: scale.counts_per_force,
            counts_per_torque: scale.counts_per_torque,
        }
    }
}

/// Counters of the emulated box.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NetFtCanStats {
    /// TCP clients accepted.
    pub connections: u64,
    /// Short-data requests answered.
    pub samples: u64,
    /// Bias requests.
    pub biases: u64,
    /// Client messages that did not parse, or came out of order.
    pub bad_messages: u64,
}

/// The box's state shared by all connections.
struct NetFtDevice {
    cfg: NetFtCanConfig,
    scale: NetFtScale,
    bias_force: [f64; 3],
    bias_torque: [f64; 3],
    sample: u16,
    stats: NetFtCanStats,
}

impl NetFtDevice {
    fn sample_for(&mut self, snap: &RigSnapshot) -> NetFtSample {
        let f: [f64; 3] = std::array::from_fn(|i| snap.force_n[i] - self.bias_force[i]);
        let t: [f64; 3] = std::array::from_fn(|i| snap.torque_nm[i] - self.bias_torque[i]);
        self.sample = self.sample.wrapping_add(1);
        self.stats.samples += 1;
        NetFtSample {
            counts: self.scale.to_counts(&f, &t),
            status: if snap.overload {
                STATUS_RANGE_EXCEEDED
            } else {
                0
            },
            sample: self.sample,
        }
    }
}

/// The running socketcand server.
pub struct NetFtCanServer {
    addr: SocketAddr,
    device: Arc<Mutex<NetFtDevice>>,
    stop: Arc<AtomicBool>,
    accept_thread: Option<JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl NetFtCanServer {
    /// Bind 127.0.0.1:`cfg.port` and serve the load cell of `snapshot`.
    pub fn start(cfg: NetFtCanConfig, snapshot: SharedSnapshot) -> io::Result<Self> {
        let invalid = |m: String| io::Error::new(ErrorKind::InvalidInput, m);
        if cfg.base_id + 6 > 0x7FF {
            return Err(invalid(format!(
                "netft_can.base_id {:#x}: base+6 must be a standard 11-bit id",
                cfg.base_id
            )));
        }
        if !(cfg.counts_per_force > 0.0 && cfg.counts_per_torque > 0.0) {
            return Err(invalid("netft_can counts per unit must be positive".into()));
        }
        let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, cfg.port))?;
        let addr = listener.local_addr()?;
        let scale = NetFtScale {
            counts_per_force: cfg.counts_per_force,
            counts_per_torque: cfg.counts_per_torque,
        };
        let device = Arc::new(Mutex::new(NetFtDevice {
            cfg,
            scale,
            bias_force: [0.0; 3],
            bias_torque: [0.0; 3],
            sample: 0,
            stats: NetFtCanStats::default(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let accept_thread = {
            let (device, stop) = (device.clone(), stop.clone());
            std::thread::Builder::new()
                .name("socketcand-accept".into())
                .spawn(move || {
                    let mut clients = Vec::new();
                    for conn in listener.incoming() {
                        if stop.load(Ordering::SeqCst) {
                            break;
                        }
                        let Ok(conn) = conn else { continue };
                        lock(&device).stats.connections += 1;
                        let (device, stop, snapshot) =
                            (device.clone(), stop.clone(), snapshot.clone());
                        if let Ok(t) = std::thread::Builder::new()
                            .name("socketcand-client".into())
                            .spawn(move || {
                                // A client that breaks the connection only ends its own thread.
                                let _ = serve_client(conn, &device, &snapshot, &stop);
                            })
                        {
                            clients.push(t);
                        }
                        clients.retain(|t| !t.is_finished());
                    }
                    clients.into_iter().for_each(|t| {
                        let _ = t.join();
                    });
                })?
        };
        Ok(NetFtCanServer {
            addr,
            device,
            stop,
            accept_thread: Some(accept_thread),
        })
    }

    /// The bound address (127.0.0.1:port).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The bound port.
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// The configured base CAN ID.
    pub fn base_id(&self) -> u32 {
        lock(&self.device).cfg.base_id
    }

    /// Counters so far.
    pub fn stats(&self) -> NetFtCanStats {
        lock(&self.device).stats
    }

    /// Stop accepting, close every connection and join the threads.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.accept_thread.take() {
            let _ = TcpStream::connect(self.addr); // wakes the blocking accept
            let _ = t.join();
        }
    }
}

impl Drop for NetFtCanServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Phase {
    Greeted,
    Opened,
    Raw,
}

fn serve_client(
    mut conn: TcpStream,
    device: &Mutex<NetFtDevice>,
    snapshot: &SharedSnapshot,
    stop: &AtomicBool,
) -> io::Result<()> {
    conn.set_nodelay(true)?;
    // Short timeout only so that `stop` is noticed; no data means nothing to do.
    conn.set_read_timeout(Some(Duration::from_millis(50)))?;
    conn.write_all(b"< hi >")?;
    let mut phase = Phase::Greeted;
    let mut splitter = MessageSplitter::default();
    let mut buf = [0u8; 1024];
    while !stop.load(Ordering::SeqCst) {
        let n = match conn.read(&mut buf) {
            Ok(0) => return Ok(()), // client closed
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            Err(e) => return Err(e),
        };
        splitter.push(&buf[..n]);
        while let Some(body) = splitter.next_message() {
            let reply = answer(&body, &mut phase, device, snapshot);
            if !reply.is_empty() {
                conn.write_all(reply.as_bytes())?;
            }
        }
    }
    Ok(())
}

/// What the server writes back for one client message (may be empty).
fn answer(
    body: &str,
    phase: &mut Phase,
    device: &Mutex<NetFtDevice>,
    snapshot: &SharedSnapshot,
) -> String {
    let mut dev = lock(device);
    let msg = match parse_client_message(body) {
        Ok(m) => m,
        Err(_) => {
            dev.stats.bad_messages += 1;
            return "< error bad message >".into();
        }
    };
    match (msg, *phase) {
        (ClientMessage::Open(bus), Phase::Greeted) if bus == dev.cfg.bus => {
            *phase = Phase::Opened;
            "< ok >".into()
        }
        (ClientMessage::Open(_), Phase::Greeted) => {
            dev.stats.bad_messages += 1;
            "< error could not open bus >".into()
        }
        (ClientMessage::RawMode, Phase::Opened) => {
            *phase = Phase::Raw;
            "< ok >".into()
        }
        (
            ClientMessage::Send {
                id,
                extended: false,
                data,
            },
            Phase::Raw,
        ) if id == dev.cfg.base_id => match data.as_slice() {
            [REQUEST_SHORT] => {
                let snap = lock(snapshot).clone();
                let sample = dev.sample_for(&snap);
                let base = dev.cfg.base_id;
                encode_short(&sample)
                    .iter()
                    .map(|(offset, bytes)| format_frame(base + offset, false, snap.t_s, bytes))
                    .collect()
            }
            [REQUEST_BIAS] => {
                let snap = lock(snapshot).clone();
                dev.bias_force = snap.force_n;
                dev.bias_torque = snap.torque_nm;
                dev.stats.biases += 1;
                String::new()
            }
            _ => {
                dev.stats.bad_messages += 1;
                String::new()
            }
        },
        // Frames for other IDs go onto a bus nobody else listens to.
        (ClientMessage::Send { .. }, Phase::Raw) => String::new(),
        _ => {
            dev.stats.bad_messages += 1;
            "< error unexpected command >".into()
        }
    }
}
