//! TCP (`socket://host:port`, pyserial's spelling): the emulator's optional
//! listener, or a serial-to-network bridge.
use std::net::{TcpStream, ToSocketAddrs};
use std::os::fd::AsRawFd;
use std::time::Duration;

use super::{fd, Transport, TransportError, WRITE_TIMEOUT};

/// How long to wait for the TCP handshake.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);

/// A connected TCP stream.
pub struct TcpTransport {
    stream: TcpStream,
    address: String,
}

impl TcpTransport {
    /// Connect to `host:port`.
    pub fn connect(address: &str) -> Result<Self, TransportError> {
        let mut candidates = address
            .to_socket_addrs()
            .map_err(|e| TransportError::BadUrl(format!("socket://{address}: {e}")))?;
        let target = candidates
            .next()
            .ok_or_else(|| TransportError::BadUrl(format!("socket://{address}: no address")))?;
        let stream =
            TcpStream::connect_timeout(&target, CONNECT_TIMEOUT).map_err(|e| match e.kind() {
                std::io::ErrorKind::ConnectionRefused => TransportError::NotFound {
                    path: format!("socket://{address}"),
                },
                _ => TransportError::Io(e),
            })?;
        // Frames are small and latency matters more than packing.
        stream.set_nodelay(true)?;
        Ok(TcpTransport {
            stream,
            address: address.to_string(),
        })
    }
}

impl Transport for TcpTransport {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        fd::read_timeout(self.stream.as_raw_fd(), buf, timeout)
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        fd::write_all_timeout(
            self.stream.as_raw_fd(),
            bytes,
            WRITE_TIMEOUT,
            fd::WriteKind::Socket,
        )
    }

    fn describe(&self) -> String {
        format!("socket://{}", self.address)
    }
}
