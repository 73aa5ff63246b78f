//! The shared skeleton of the UDP servers (RDT, NatNet): one socket on
//! 127.0.0.1, a device that answers datagrams, and a periodic emission either
//! paced by the server's own thread (real time) or driven by the virtual rig
//! through [`UdpServer::emit_for`] (virtual time, no sleeping).
use std::io::{self, ErrorKind};
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::os::fd::AsFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};

use crate::plant::{RigSnapshot, SharedSnapshot};

/// The protocol logic behind a [`UdpServer`]. `now_s` is the server's time
/// line: wall seconds since start when paced, the plant's `t_s` in virtual time.
pub trait UdpDevice: Send + 'static {
    /// The device's counters.
    type Stats: Copy;
    /// A datagram arrived from `from`.
    fn on_datagram(&mut self, socket: &UdpSocket, from: SocketAddr, bytes: &[u8], now_s: f64);
    /// The periodic emission for the rig state `snapshot`.
    fn on_tick(&mut self, socket: &UdpSocket, snapshot: &RigSnapshot, now_s: f64);
    /// Counters so far.
    fn stats(&self) -> Self::Stats;
    /// The client the device streams to, if any.
    fn client(&self) -> Option<SocketAddr>;
}

/// A running UDP server around a device `D`. Each protocol adds its own
/// `start(cfg, snapshot)` (see `RdtServer`, `NatNetServer`).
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
    pub fn bind(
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

    /// The bound port.
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// The device's counters so far.
    pub fn stats(&self) -> D::Stats {
        self.device().stats()
    }

    /// The client the device streams to, if any.
    pub fn client(&self) -> Option<SocketAddr> {
        self.device().client()
    }

    /// The protocol state, e.g. to read its counters.
    pub fn device(&self) -> MutexGuard<'_, D> {
        lock(&self.device)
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

    /// Stop serving: end the thread (if any) and close the socket.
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
    // Non-blocking reads plus poll(2): SO_RCVTIMEO rounds to scheduler ticks
    // (10 ms at HZ=100), which would cap the stream near 100 Hz.
    if socket.set_nonblocking(true).is_err() {
        return;
    }
    while !stop.load(Ordering::SeqCst) {
        loop {
            match socket.recv_from(&mut buf) {
                Ok((n, from)) if !stop.load(Ordering::SeqCst) => {
                    let t = start.elapsed().as_secs_f64();
                    lock(device).on_datagram(socket, from, &buf[..n], t);
                }
                Ok(_) => return,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => break, // WouldBlock: drained (an ICMP report ends the round too)
            }
        }
        let now = Instant::now();
        if now >= next {
            let snap = lock(snapshot).clone();
            let t = now.duration_since(start).as_secs_f64();
            lock(device).on_tick(socket, &snap, t);
            next += period;
            if next < now {
                next = now + period; // fell behind (a stalled machine): skip the missed ticks
            }
            continue;
        }
        // Wait for a request, at most until the next absolute deadline (so no
        // drift); whole milliseconds, rounded up.
        let wait_ms = (next - now).as_micros().div_ceil(1000);
        let timeout = PollTimeout::try_from(wait_ms).unwrap_or(PollTimeout::MAX);
        let _ = poll(
            &mut [PollFd::new(socket.as_fd(), PollFlags::POLLIN)],
            timeout,
        );
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
