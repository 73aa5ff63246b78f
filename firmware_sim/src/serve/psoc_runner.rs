//! Real time: one thread runs the firmware and the plant on the monotonic
//! clock and serves the PSoC link on a pty (and optionally TCP), with the
//! configured stream faults, including disconnect-and-reappear.
use std::io;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use psg_io::clock::monotonic_ns;

use super::faults::{FaultStats, StreamFaults};
use super::pty::PtyLink;
use super::tcp::TcpLink;
use crate::config::Behaviour;
use crate::device::Device;
use crate::plant::SharedSnapshot;

/// Bytes waiting for a slow host before new output is dropped (the size of
/// a pty's buffer; a USB host that stops reading loses samples the same way).
const PENDING_LIMIT: usize = 16 * 1024;

/// Where the PSoC link can be reached, and what happened to it.
#[derive(Clone, Debug, Default)]
pub struct LinkStatus {
    /// Current pty slave path (None while disconnected).
    pub pty: Option<String>,
    /// The stable symlink, if configured.
    pub symlink: Option<String>,
    /// `127.0.0.1:PORT` of the TCP listener, if enabled.
    pub tcp: Option<String>,
    /// Times the pty was closed by the disconnect fault.
    pub disconnects: u64,
    /// Output bytes a slow host never took.
    pub overflowed_bytes: u64,
    pub faults: FaultStats,
}

/// Options of the real-time PSoC link.
#[derive(Clone, Debug, Default)]
pub struct PsocLinkOptions {
    /// Stable symlink that points at the current pty.
    pub symlink: Option<PathBuf>,
    /// Also listen on 127.0.0.1:port (0 = a free port).
    pub tcp_port: Option<u16>,
}

struct Shared {
    device: Mutex<Device>,
    status: Mutex<LinkStatus>,
    stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The running board on its links.
pub struct PsocRunner {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl PsocRunner {
    /// Open the pty (and the TCP listener) and start the board's thread.
    pub fn start(
        device: Device,
        seed: u64,
        options: PsocLinkOptions,
        snapshot: SharedSnapshot,
    ) -> io::Result<PsocRunner> {
        let pty = PtyLink::open(options.symlink.as_deref())?;
        let tcp = options.tcp_port.map(TcpLink::bind).transpose()?;
        let faults = StreamFaults::new(&device.rig().config().faults, seed);
        let status = LinkStatus {
            pty: Some(pty.path().display().to_string()),
            symlink: options.symlink.as_ref().map(|p| p.display().to_string()),
            tcp: tcp
                .as_ref()
                .map(|t| t.addr())
                .transpose()?
                .map(|a| a.to_string()),
            ..LinkStatus::default()
        };
        let shared = Arc::new(Shared {
            device: Mutex::new(device),
            status: Mutex::new(status),
            stop: AtomicBool::new(false),
        });
        let worker = Worker {
            shared: shared.clone(),
            pty: Some(pty),
            tcp,
            faults,
            snapshot,
            symlink: options.symlink,
            pending: Vec::new(),
        };
        let thread = std::thread::Builder::new()
            .name("psoc-emulator".into())
            .spawn(move || worker.run())?;
        Ok(PsocRunner {
            shared,
            thread: Some(thread),
        })
    }

    pub fn status(&self) -> LinkStatus {
        lock(&self.shared.status).clone()
    }

    pub fn set_behaviour(&self, behaviour: Behaviour) {
        lock(&self.shared.device).set_behaviour(behaviour);
    }

    /// Run `f` on the device (tests, diagnostics).
    pub fn with_device<R>(&self, f: impl FnOnce(&Device) -> R) -> R {
        f(&lock(&self.shared.device))
    }

    /// Stop the thread and close the links.
    pub fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for PsocRunner {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Worker {
    shared: Arc<Shared>,
    pty: Option<PtyLink>,
    tcp: Option<TcpLink>,
    faults: StreamFaults,
    snapshot: SharedSnapshot,
    symlink: Option<PathBuf>,
    /// Faulted output not yet taken by the pty.
    pending: Vec<u8>,
}

impl Worker {
    fn run(mut self) {
        psg_io::clock::reduce_timer_slack();
        let boot_ns = monotonic_ns();
        let now_us = move || (monotonic_ns() - boot_ns) / 1000;
        let mut buf = [0u8; 4096];
        let mut rx = Vec::new(); // what the host sent since the previous pass
        let mut out = Vec::new();
        let mut wire = Vec::new();
        let mut disconnect: Option<(u64, u64)> = None; // (close at, reopen at), µs
        let mut armed = false;
        while !self.shared.stop.load(Ordering::SeqCst) {
            self.wait_for_input();
            let now = now_us();
            let mut device = lock(&self.shared.device);
            // Host → device.
            rx.clear();
            if let Some(pty) = self.pty.as_mut() {
                while let Ok(n @ 1..) = pty.read(&mut buf) {
                    rx.extend_from_slice(&buf[..n]);
                }
            }
            if let Some(tcp) = self.tcp.as_mut() {
                tcp.accept_pending();
                loop {
                    let n = tcp.read(&mut buf);
                    if n == 0 {
                        break;
                    }
                    rx.extend_from_slice(&buf[..n]);
                }
            }
            device.advance_receiving(now, &rx);
            out.clear();
            device.take_output(&mut out);
            if !armed {
                if let Some(first) = device.first_start_us() {
                    armed = true;
                    self.faults.arm(first);
                    let f = &device.rig().config().faults;
                    disconnect = f.disconnect_at_s.map(|at| {
                        let close = first + (at * 1e6) as u64;
                        (close, close + (f.reconnect_after_s * 1e6) as u64)
                    });
                }
            }
            // The unplug: the board loses power and reboots, the pty vanishes.
            if let Some((close_at, reopen_at)) = disconnect {
                if now >= close_at && self.pty.is_some() {
                    self.pty = None;
                    self.pending.clear();
                    device.reboot();
                    out.clear();
                    let mut st = lock(&self.shared.status);
                    st.pty = None;
                    st.disconnects += 1;
                }
                if now >= reopen_at && self.pty.is_none() {
                    if let Ok(pty) = PtyLink::open(self.symlink.as_deref()) {
                        lock(&self.shared.status).pty = Some(pty.path().display().to_string());
                        self.pty = Some(pty);
                    }
                    disconnect = None;
                }
            }
            {
                let mut snap = lock(&self.snapshot);
                snap.clone_from(device.snapshot());
            }
            drop(device);
            wire.clear();
            self.faults.apply(now, &out, &mut wire);
            self.send(&wire);
            lock(&self.shared.status).faults = self.faults.stats();
        }
    }

    /// Sleep until the host sends something or the next plant step is due (1 ms).
    fn wait_for_input(&self) {
        // TCP is polled every pass anyway: the 1 ms step bounds its latency.
        let mut fds = Vec::with_capacity(1);
        if let Some(pty) = self.pty.as_ref() {
            fds.push(PollFd::new(pty.fd(), PollFlags::POLLIN));
        }
        let _ = poll(&mut fds, PollTimeout::from(1u8));
    }

    fn send(&mut self, wire: &[u8]) {
        if let Some(tcp) = self.tcp.as_mut() {
            tcp.write(wire);
        }
        let Some(pty) = self.pty.as_mut() else { return };
        let room = PENDING_LIMIT.saturating_sub(self.pending.len());
        let take = wire.len().min(room);
        self.pending.extend_from_slice(&wire[..take]);
        if take < wire.len() {
            lock(&self.shared.status).overflowed_bytes += (wire.len() - take) as u64;
        }
        if let Ok(n) = pty.write(&self.pending) {
            self.pending.drain(..n);
        }
    }
}
