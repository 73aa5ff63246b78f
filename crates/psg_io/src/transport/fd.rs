//! Timed reads and writes on a raw file descriptor, shared by the serial and
//! TCP transports: `ppoll` for the wait (nanosecond timeout, restarted on
//! EINTR) and plain `read`/`write`, so every errno reaches us intact.
use std::io;
use std::os::fd::RawFd;
use std::time::{Duration, Instant};

use super::{is_disconnect, TransportError};

/// Wait until `fd` has `events` or `timeout` passes. Ok(None) = timeout.
fn wait(
    fd: RawFd,
    events: libc::c_short,
    timeout: Duration,
) -> Result<Option<libc::c_short>, TransportError> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let spec = libc::timespec {
            tv_sec: left.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: left.subsec_nanos() as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd,
            events,
            revents: 0,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let ready = unsafe { libc::ppoll(&mut pfd, 1, &spec, std::ptr::null()) };
        if ready < 0 {
            let err = io::Error::last_os_error();
            if err.kind() == io::ErrorKind::Interrupted {
                continue;
            }
            return Err(TransportError::Io(err));
        }
        return Ok(if ready == 0 { None } else { Some(pfd.revents) });
    }
}

fn map_io(err: io::Error) -> TransportError {
    if is_disconnect(&err) {
        TransportError::Disconnected
    } else {
        TransportError::Io(err)
    }
}

/// Read what is available, waiting up to `timeout` for the first byte.
/// Ok(0) = timeout; a hang-up or end of file = `Disconnected`.
pub(super) fn read_timeout(
    fd: RawFd,
    buf: &mut [u8],
    timeout: Duration,
) -> Result<usize, TransportError> {
    if buf.is_empty() {
        return Ok(0);
    }
    let Some(revents) = wait(fd, libc::POLLIN, timeout)? else {
        return Ok(0);
    };
    if revents & libc::POLLNVAL != 0 {
        return Err(TransportError::Disconnected);
    }
    // POLLHUP with POLLIN still has bytes to drain: read them first; the
    // next read then reports the hang-up.
    loop {
        // SAFETY: buf is a valid, writable region of buf.len() bytes.
        let n = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            return Ok(n as usize);
        }
        if n == 0 {
            return Err(TransportError::Disconnected);
        }
        let err = io::Error::last_os_error();
        match err.kind() {
            io::ErrorKind::Interrupted => continue,
            io::ErrorKind::WouldBlock => return Ok(0),
            _ => return Err(map_io(err)),
        }
    }
}

/// How to hand bytes to the kernel.
#[derive(Clone, Copy)]
pub(super) enum WriteKind {
    /// `write(2)`, for ttys.
    File,
    /// `send(2)` with MSG_NOSIGNAL: a closed peer is EPIPE, never SIGPIPE.
    Socket,
}

/// Write every byte, giving up after `timeout` without progress.
pub(super) fn write_all_timeout(
    fd: RawFd,
    mut bytes: &[u8],
    timeout: Duration,
    kind: WriteKind,
) -> Result<(), TransportError> {
    while !bytes.is_empty() {
        match wait(fd, libc::POLLOUT, timeout)? {
            None => return Err(TransportError::WriteTimeout(timeout)),
            Some(revents) if revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 => {
                return Err(TransportError::Disconnected)
            }
            Some(_) => {}
        }
        // SAFETY: bytes is a valid readable region of bytes.len() bytes.
        let n = unsafe {
            match kind {
                WriteKind::File => libc::write(fd, bytes.as_ptr().cast(), bytes.len()),
                WriteKind::Socket => {
                    libc::send(fd, bytes.as_ptr().cast(), bytes.len(), libc::MSG_NOSIGNAL)
                }
            }
        };
        if n < 0 {
            let err = io::Error::last_os_error();
            match err.kind() {
                io::ErrorKind::Interrupted | io::ErrorKind::WouldBlock => continue,
                _ => return Err(map_io(err)),
            }
        }
        bytes = &bytes[n as usize..];
    }
    Ok(())
}

/// A transport over any owned file descriptor: the master side of a pty
/// (what an emulator serves), a pipe, an accepted socket.
pub struct FdTransport {
    fd: std::os::fd::OwnedFd,
    name: String,
    kind: WriteKind,
}

impl FdTransport {
    /// Wrap a tty or pipe end (`write(2)`).
    pub fn new(fd: std::os::fd::OwnedFd, name: impl Into<String>) -> Self {
        FdTransport {
            fd,
            name: name.into(),
            kind: WriteKind::File,
        }
    }

    /// Wrap a connected socket (`send(2)` without SIGPIPE).
    pub fn socket(fd: std::os::fd::OwnedFd, name: impl Into<String>) -> Self {
        FdTransport {
            fd,
            name: name.into(),
            kind: WriteKind::Socket,
        }
    }
}

impl super::Transport for FdTransport {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        use std::os::fd::AsRawFd;
        read_timeout(self.fd.as_raw_fd(), buf, timeout)
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        use std::os::fd::AsRawFd;
        write_all_timeout(self.fd.as_raw_fd(), bytes, super::WRITE_TIMEOUT, self.kind)
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}
