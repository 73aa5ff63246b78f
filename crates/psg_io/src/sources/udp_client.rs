//! The client side that the RDT and NatNet sources share: a connected,
//! non-blocking UDP socket (a sampler tick never waits on it), how long the
//! device has been silent, and the latch that counts each loss of the device
//! once in `SourceStats::disconnects`.
//!
//! Arrival times: the socket asks the kernel to stamp every datagram on
//! receipt (`SO_TIMESTAMPNS`, `CLOCK_REALTIME`). A receive reports how long
//! ago the datagram arrived, so a source stamps its reading with
//! `now_ns − age` on the sampler clock: the age columns then show the real
//! age, not the time since the sampler last polled. (Linux turns stamping on
//! asynchronously the first time a host asks for it; a datagram received
//! before that is stamped when read, so its age reads about 0.)
use std::io::{self, ErrorKind};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::Duration;

use crate::source::{SourceError, SourceStats};

/// What one non-blocking receive found.
pub(crate) enum Received {
    /// A datagram of `len` bytes is at the start of the buffer; it arrived
    /// `age_ns` ago by the kernel's receive stamp (`None`: no stamp).
    Datagram { len: usize, age_ns: Option<u64> },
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
        // Without kernel stamps (not Linux-like) a datagram's age reads as 0 at its poll.
        let _ = enable_receive_stamps(&socket);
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
            return match recv_stamped(&self.socket, buf) {
                Ok((len, stamp)) => Ok(Received::Datagram {
                    len,
                    age_ns: stamp.map(age_since_realtime),
                }),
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

/// Ask the kernel to stamp each received datagram (`SO_TIMESTAMPNS`).
fn enable_receive_stamps(socket: &UdpSocket) -> io::Result<()> {
    let on: libc::c_int = 1;
    // SAFETY: a valid socket fd, and a pointer to a c_int with its size.
    let rc = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            (&on as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// One non-blocking `recvmsg`: the datagram's length and its kernel receive
/// stamp (`CLOCK_REALTIME` ns), when the socket delivered one.
fn recv_stamped(socket: &UdpSocket, buf: &mut [u8]) -> io::Result<(usize, Option<u64>)> {
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    // Room for one SCM_TIMESTAMPNS message, 8-byte aligned as cmsghdr needs.
    let mut control = [0u64; 8];
    // SAFETY: msghdr is plain data; zeroed is a valid empty header.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.as_mut_ptr().cast();
    msg.msg_controllen = std::mem::size_of_val(&control) as _;
    // SAFETY: msg points at a live iovec over `buf` and at `control`, both
    // outliving the call; the kernel writes at most their stated lengths.
    let n = unsafe { libc::recvmsg(socket.as_raw_fd(), &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    let mut stamp = None;
    // SAFETY: the CMSG_* walk stays inside msg_control/msg_controllen as
    // returned by the kernel; the payload is read unaligned.
    unsafe {
        let mut cmsg = libc::CMSG_FIRSTHDR(&msg);
        while !cmsg.is_null() {
            if (*cmsg).cmsg_level == libc::SOL_SOCKET && (*cmsg).cmsg_type == libc::SCM_TIMESTAMPNS
            {
                let ts = std::ptr::read_unaligned(libc::CMSG_DATA(cmsg).cast::<libc::timespec>());
                stamp = Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
            }
            cmsg = libc::CMSG_NXTHDR(&msg, cmsg);
        }
    }
    Ok((n as usize, stamp))
}

/// How long ago (ns) a `CLOCK_REALTIME` stamp was; 0 if the clock stepped back.
fn age_since_realtime(stamp_ns: u64) -> u64 {
    use nix::time::{clock_gettime, ClockId};
    match clock_gettime(ClockId::CLOCK_REALTIME) {
        Ok(now) => {
            (now.tv_sec() as u64 * 1_000_000_000 + now.tv_nsec() as u64).saturating_sub(stamp_ns)
        }
        Err(_) => 0,
    }
}
