//! Byte-stream transports: the only layer that touches the OS.
//!
//! ```text
//! pub trait Transport: Send {
//!     fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError>; // Ok(0) = timeout
//!     fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
//!     fn describe(&self) -> String;
//! }
//! pub fn open(url_or_path: &str) -> Result<Box<dyn Transport>, TransportError>;
//! pub fn memory_pair() -> (MemoryTransport, MemoryTransport);
//! ```
//!
//! The transport is chosen by URL, as pyserial does it: a path
//! (`/dev/ttyACM0`, `/dev/pts/7`) is a serial tty, `socket://host:port` is
//! TCP. An unplugged device or a closed peer is [`TransportError::Disconnected`]
//! (never a hang, never a panic); opening the same URL again reconnects.
use std::time::Duration;

mod fd;
mod memory;
mod serial;
mod tcp;

pub use fd::FdTransport;
pub use memory::{memory_pair, MemoryTransport};
pub use serial::SerialTransport;
pub use tcp::TcpTransport;

/// What to do when a USB CDC port is busy right after plugging in
/// (docs/hardware.md §6): ModemManager probes new ttyACM ports for ~10 s.
pub const MODEM_MANAGER_HINT: &str = "the port is held by another process; right after plugging \
in, ModemManager probes new ttyACM ports for about 10 s. Wait and retry, or add a udev rule \
ATTRS{idVendor}==\"04b4\", ENV{ID_MM_DEVICE_IGNORE}=\"1\" (then `udevadm control --reload`), \
and check `fuser <port>` for another program holding it";

/// A bidirectional byte stream to a device.
pub trait Transport: Send {
    /// Read what is available into `buf`, waiting at most `timeout` for the
    /// first byte. `Ok(0)` means the timeout passed without data (a zero
    /// timeout makes this a non-blocking poll); end of stream is
    /// `Err(Disconnected)`.
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError>;
    /// Write every byte or fail.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Human-readable endpoint, for logs and error messages.
    fn describe(&self) -> String;
}

/// Why a transport could not be opened or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// Nothing exists at this path (not plugged in, wrong name), or nothing
    /// listens at this `socket://` address (connection refused).
    #[error("{}", not_found_message(path))]
    NotFound { path: String },
    /// The port exists but another process holds it.
    #[error("port {path:?} is busy: {hint}")]
    Busy { path: String, hint: &'static str },
    /// We may not open it.
    #[error("permission denied opening {path:?} (add yourself to the `dialout` group)")]
    PermissionDenied { path: String },
    /// The peer is gone: device unplugged, pty master closed, socket closed.
    #[error("device disconnected")]
    Disconnected,
    /// A write could not complete in time (the device stopped reading).
    #[error("write timed out after {0:?}")]
    WriteTimeout(Duration),
    /// The URL cannot be parsed.
    #[error("bad transport URL: {0}")]
    BadUrl(String),
    /// Any other OS error.
    #[error("transport I/O error: {0}")]
    Io(#[from] std::io::Error),
}

/// The hint fits the kind of endpoint: a TCP peer is not plugged in, it listens.
fn not_found_message(path: &str) -> String {
    if path.starts_with("socket://") {
        format!(
            "nothing listens at {path:?} (connection refused): is the server running and the port right? \
             (the emulator serves TCP only with `python -m psg.sim --tcp-port PORT`)"
        )
    } else {
        format!("no device at {path:?} (is it plugged in? ptys are not listed by port scanners: pass the path)")
    }
}

/// How long a write may block before the device is declared stuck.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(1);

/// Open a transport by URL or path: `socket://HOST:PORT` for TCP, anything
/// else (`/dev/ttyACM0`, `/dev/pts/N`, `COM3`) as a serial port.
pub fn open(url_or_path: &str) -> Result<Box<dyn Transport>, TransportError> {
    if let Some(address) = url_or_path.strip_prefix("socket://") {
        return Ok(Box::new(TcpTransport::connect(address)?));
    }
    if let Some((scheme, _)) = url_or_path.split_once("://") {
        return Err(TransportError::BadUrl(format!(
            "{url_or_path:?}: unknown scheme {scheme:?} (use a tty path or socket://host:port)"
        )));
    }
    if url_or_path.is_empty() {
        return Err(TransportError::BadUrl("empty port path".into()));
    }
    Ok(Box::new(SerialTransport::open(url_or_path)?))
}

/// True for the error kinds that mean "the peer is gone".
fn is_disconnect(err: &std::io::Error) -> bool {
    use std::io::ErrorKind as K;
    matches!(
        err.kind(),
        K::BrokenPipe
            | K::ConnectionReset
            | K::ConnectionAborted
            | K::NotConnected
            | K::UnexpectedEof
    ) || matches!(
        err.raw_os_error(),
        Some(libc::EIO) | Some(libc::ENXIO) | Some(libc::ENODEV)
    )
}
