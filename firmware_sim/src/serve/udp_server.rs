//! The shared skeleton of the UDP servers (RDT, NatNet): one socket on
//! 127.0.0.1, a device that answers datagrams, and a periodic emission either
//! paced by the server's own thread (real time) or driven by the virtual rig
//! through [`UdpServer::emit_for`] (virtual time, no sleeping).
use std::io::{self, ErrorKind};
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::plant::{RigSnapshot, SharedSnapshot};

/// The protocol logic behind a [`UdpServer`]. `now_s` is the server's time
/// line: wall seconds since start when paced, the plant's `t_s` in virtual time.
pub trait UdpDevice: Send + 'static {
    /// A datagram arrived from `from`.
    fn on_datagram(&mut self, socket: &UdpSocket, from: SocketAddr, bytes: &[u8], now_s: f64);
    /// The periodic emission for the rig state `snapshot`.
    fn on_tick(&mut self, socket: &UdpSocket, snapshot: &RigSnapshot, now_s: f64);
}

/// A running UDP server around a device `D`.
pub struct UdpServer<D: UdpDevice> {
    socket: Arc<UdpSocket>,
    device: Arc<Mutex<D>>,
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl<D: UdpDevice> UdpServer<D> {
    /// Bind 127.0.0.1:`port` (0 = a free port). With `rate_hz = Some(r)` a
    /// thread emits at `r` on absolute deadlines and answers requests; with
    /// `None` nothing runs until [`emit_for`](Self::emit_for) is called.
    pub fn start(
        port: u16,
        rate_hz: Option<f64>,
        device: D,
        snapshot: SharedSnapshot,
        thread_name: &str,
    ) -> io::Result<Self> {
        let socket = Arc::new(UdpSocket::bind((Ipv4Addr::LOCALHOST, port))?);
        let addr = socket.local_addr()?;
        let device = Arc::new(Mutex::new(device));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = match rate_hz {
            Some(rate) if rate.is_finite() && rate > 0.0 => {
                let (socket, device, stop) = (socket.clone(), device.clone(), stop.clone());
                let period = Duration::from_secs_f64(1.0 / rate);
                Some(
                    std::thread::Builder::new()
                        .name(thread_name.to_string())
                        .spawn(move || {
                            run_paced(&socket, &device, &snapshot, &stop, period);
                        })?,
                )
            }
            Some(rate) => {
                return Err(io::Error::new(
                    ErrorKind::InvalidInput,
                    format!("rate {rate} Hz is not positive"),
                ))
            }
            None => {
                socket.set_nonblocking(true)?;
                None
            }
        };
        Ok(UdpServer {
            socket,
            device,
            addr,
            stop,
            thread,
        })
    }

    /// The bound address (always 127.0.0.1).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The protocol state, e.g. to read its counters.
    pub fn device(&self) -> MutexGuard<'_, D> {
        self.device.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Virtual time: answer every datagram that has arrived, then emit for
    /// `snapshot` at once (the plant's `t_s` is the server's clock). With a
    /// paced thread running it only emits (the thread answers the requests).
    pub fn emit_for(&self, snapshot: &RigSnapshot) {
        let mut device = self.device();
        if self.thread.is_none() {
            let mut buf = [0u8; 2048];
            loop {
                match self.socket.recv_from(&mut buf) {
                    Ok((n, from)) => {
                        device.on_datagram(&self.socket, from, &buf[..n], snapshot.t_s)
                    }
                    Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                    // WouldBlock: drained. Other errors (an ICMP report) end this round too.
                    Err(_) => break,
                }
            }
        }
        device.on_tick(&self.socket, snapshot, snapshot.t_s);
    }

    /// Stop the thread (if any) and close the socket.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            // Wake the blocking receive with an empty datagram to ourselves.
            let _ =
                UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).and_then(|s| s.send_to(&[], self.addr));
            let _ = thread.join();
        }
    }
}

impl<D: UdpDevice> Drop for UdpServer<D> {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn run_paced<D: UdpDevice>(
    socket: &UdpSocket,
    device: &Mutex<D>,
    snapshot: &SharedSnapshot,
    stop: &AtomicBool,
    period: Duration,
) {
    let start = Instant::now();
    let mut next = start + period;
    let mut buf = [0u8; 2048];
    while !stop.load(Ordering::SeqCst) {
        let now = Instant::now();
        if now >= next {
            let snap = snapshot.lock().unwrap_or_else(|p| p.into_inner()).clone();
            let t = now.duration_since(start).as_secs_f64();
            device
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .on_tick(socket, &snap, t);
            next += period;
            if next < now {
                next = now + period; // fell behind (a stalled machine): skip the missed ticks
            }
            continue;
        }
        // Wait for a request, at most until the next deadline (absolute, so no drift).
        let _ = socket.set_read_timeout(Some((next - now).max(Duration::from_micros(100))));
        match socket.recv_from(&mut buf) {
            Ok((n, from)) if !stop.load(Ordering::SeqCst) => {
                let t = start.elapsed().as_secs_f64();
                device
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .on_datagram(socket, from, &buf[..n], t);
            }
            _ => {}
        }
    }
}
