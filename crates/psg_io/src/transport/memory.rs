//! An in-memory duplex pipe: two ends, each reading what the other writes.
//! Used by unit tests and by the emulator in virtual time (no OS, no sleep).
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use super::{Transport, TransportError};

/// One direction of the pipe.
#[derive(Default)]
struct Channel {
    state: Mutex<ChannelState>,
    readable: Condvar,
}

#[derive(Default)]
struct ChannelState {
    bytes: VecDeque<u8>,
    writer_closed: bool,
    reader_closed: bool,
}

/// One end of a [`memory_pair`]. Dropping (or [`hang_up`](Self::hang_up))
/// an end makes the other end see `Disconnected` once it has drained the
/// bytes already sent, as an unplugged USB device would.
pub struct MemoryTransport {
    incoming: Arc<Channel>,
    outgoing: Arc<Channel>,
    name: &'static str,
}

/// A connected pair of in-memory transports (`host`, `device`).
pub fn memory_pair() -> (MemoryTransport, MemoryTransport) {
    let a = Arc::new(Channel::default());
    let b = Arc::new(Channel::default());
    (
        MemoryTransport {
            incoming: a.clone(),
            outgoing: b.clone(),
            name: "memory:host",
        },
        MemoryTransport {
            incoming: b,
            outgoing: a,
            name: "memory:device",
        },
    )
}

fn lock(channel: &Channel) -> std::sync::MutexGuard<'_, ChannelState> {
    channel.state.lock().unwrap_or_else(|p| p.into_inner())
}

impl MemoryTransport {
    /// Close both directions now, as if the cable were pulled.
    pub fn hang_up(&mut self) {
        lock(&self.outgoing).writer_closed = true;
        self.outgoing.readable.notify_all();
        lock(&self.incoming).reader_closed = true;
    }

    /// Bytes sent by the other end and not read yet.
    pub fn pending(&self) -> usize {
        lock(&self.incoming).bytes.len()
    }
}

impl Transport for MemoryTransport {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let deadline = Instant::now() + timeout;
        let mut state = lock(&self.incoming);
        loop {
            if !state.bytes.is_empty() {
                let n = buf.len().min(state.bytes.len());
                for (slot, byte) in buf.iter_mut().zip(state.bytes.drain(..n)) {
                    *slot = byte;
                }
                return Ok(n);
            }
            if state.writer_closed || state.reader_closed {
                return Err(TransportError::Disconnected);
            }
            let now = Instant::now();
            if now >= deadline || buf.is_empty() {
                return Ok(0);
            }
            state = self
                .incoming
                .readable
                .wait_timeout(state, deadline - now)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let mut state = lock(&self.outgoing);
        if state.reader_closed || state.writer_closed {
            return Err(TransportError::Disconnected);
        }
        state.bytes.extend(bytes);
        drop(state);
        self.outgoing.readable.notify_all();
        Ok(())
    }

    fn describe(&self) -> String {
        self.name.to_string()
    }
}

impl Drop for MemoryTransport {
    fn drop(&mut self) {
        self.hang_up();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_cross_in_both_directions() {
        let (mut host, mut device) = memory_pair();
        host.write_all(b"ping").unwrap();
        let mut buf = [0u8; 16];
        assert_eq!(device.read(&mut buf, Duration::ZERO).unwrap(), 4);
        assert_eq!(&buf[..4], b"ping");
        device.write_all(b"pong!").unwrap();
        assert_eq!(host.read(&mut buf[..2], Duration::ZERO).unwrap(), 2);
        assert_eq!(host.read(&mut buf, Duration::ZERO).unwrap(), 3);
        assert_eq!(&buf[..3], b"ng!");
    }

    #[test]
    fn empty_read_times_out_with_zero() {
        let (mut host, _device) = memory_pair();
        let mut buf = [0u8; 4];
        assert_eq!(host.read(&mut buf, Duration::from_millis(5)).unwrap(), 0);
    }

    #[test]
    fn dropped_peer_is_disconnected_after_draining() {
        let (mut host, mut device) = memory_pair();
        device.write_all(b"last").unwrap();
        drop(device);
        let mut buf = [0u8; 8];
        assert_eq!(host.read(&mut buf, Duration::ZERO).unwrap(), 4);
        assert!(matches!(
            host.read(&mut buf, Duration::from_secs(5)),
            Err(TransportError::Disconnected)
        ));
        assert!(matches!(
            host.write_all(b"x"),
            Err(TransportError::Disconnected)
        ));
    }

    #[test]
    fn a_blocked_reader_wakes_when_the_peer_hangs_up() {
        let (mut host, device) = memory_pair();
        let reader = std::thread::spawn(move || {
            let mut buf = [0u8; 8];
            host.read(&mut buf, Duration::from_secs(30))
        });
        drop(device);
        assert!(matches!(
            reader.join().unwrap(),
            Err(TransportError::Disconnected)
        ));
    }
}
