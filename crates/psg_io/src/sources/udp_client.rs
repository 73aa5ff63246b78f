//! The client side that the RDT and NatNet sources share: a connected,
//! non-blocking UDP socket (a sampler tick never waits on it), how long the
//! device has been silent, and the latch that counts each loss of the device
//! once in `SourceStats::disconnects`.
use std::io::{self, ErrorKind};
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use crate::source::{SourceError, SourceStats};

/// What one non-blocking receive found.
pub(crate) enum Received {
    /// A datagram of this many bytes is at the start of the buffer.
    Datagram(usize),
    /// Nothing more is waiting.
    Drained,
    /// ICMP port unreachable: nobody listens at the device's address.
    Refused,
}

/// A UDP socket connected to one device.
pub(crate) struct UdpClient {
    socket: UdpSocket,
    /// The source's name, reported in `SourceError::Disconnected`.
    name: &'static str,
    /// Sampler time the device was last heard from (the first poll's, before that).
    last_heard_ns: Option<u64>,
    /// Set when the device is reported lost, cleared when it is heard again.
    silent: bool,
}

impl UdpClient {
    /// Bind a client socket (on loopback for a loopback server, the emulator;
    /// else on any interface) and connect it to `server`.
    pub(crate) fn connect(server: SocketAddr, name: &'static str) -> io::Result<Self> {
        let bind = if server.ip().is_loopback() {
            SocketAddr::from(([127, 0, 0, 1], 0))
        } else {
            SocketAddr::from(([0, 0, 0, 0], 0))
        };
        let socket = UdpSocket::bind(bind)?;
        socket.connect(server)?;
        socket.set_nonblocking(true)?;
        Ok(UdpClient {
            socket,
            name,
            last_heard_ns: None,
            silent: false,
        })
    }

    /// The address this client receives on.
    pub(crate) fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Block until a datagram is ready to read or `timeout` passes; `true` =
    /// readable. For callers that wait for data (tests, a stand-alone reader)
    /// instead of polling on a sampler tick.
    pub(crate) fn wait(&self, timeout: Duration) -> io::Result<bool> {
        use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
        use std::os::fd::AsFd;
        let mut fds = [PollFd::new(self.socket.as_fd(), PollFlags::POLLIN)];
        let timeout = PollTimeout::try_from(timeout).unwrap_or(PollTimeout::MAX);
        loop {
            match poll(&mut fds, timeout) {
                Ok(n) => return Ok(n > 0),
                Err(nix::errno::Errno::EINTR) => continue,
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Send one datagram; a refused send is the device lost.
    pub(crate) fn send(
        &mut self,
        packet: &[u8],
        stats: &mut SourceStats,
    ) -> Result<(), SourceError> {
        match self.socket.send(packet) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => Err(self.disconnected(stats)),
            Err(e) => Err(e.into()),
        }
    }

    /// Receive the next datagram into `buf` without blocking (EINTR is retried).
    pub(crate) fn recv(&self, buf: &mut [u8]) -> io::Result<Received> {
        loop {
            return match self.socket.recv(buf) {
                Ok(n) => Ok(Received::Datagram(n)),
                Err(e) if e.kind() == ErrorKind::WouldBlock => Ok(Received::Drained),
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => Ok(Received::Refused),
                Err(e) => Err(e),
            };
        }
    }

    /// The device was heard from at `now_ns`: its next loss counts again.
    pub(crate) fn heard(&mut self, now_ns: u64) {
        self.last_heard_ns = Some(now_ns);
        self.silent = false;
    }

    /// How long the device has been silent at `now_ns` (the first call starts the count).
    pub(crate) fn silence_ns(&mut self, now_ns: u64) -> u64 {
        now_ns.saturating_sub(*self.last_heard_ns.get_or_insert(now_ns))
    }

    /// The error for a lost device, counted in `stats` once per loss.
    pub(crate) fn disconnected(&mut self, stats: &mut SourceStats) -> SourceError {
        if !self.silent {
            self.silent = true;
            stats.disconnects += 1;
        }
        SourceError::Disconnected {
            name: self.name.to_string(),
        }
    }
}
