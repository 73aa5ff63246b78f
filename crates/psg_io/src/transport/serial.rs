//! A serial tty: the PSoC's USB CDC port (`/dev/ttyACM0`) or a pty
//! (`/dev/pts/N`) served by the emulator. Opened raw through `serialport`
//! (>= 4.9, which can open ptys), exclusive, baud rate ignored (CDC is virtual).
use std::os::fd::AsRawFd;
use std::time::Duration;

use serialport::{ErrorKind, SerialPort, TTYPort};

use super::{fd, Transport, TransportError, MODEM_MANAGER_HINT, WRITE_TIMEOUT};

/// A raw serial port.
pub struct SerialTransport {
    port: TTYPort,
    path: String,
}

impl SerialTransport {
    /// Open `path` raw and exclusively.
    pub fn open(path: &str) -> Result<Self, TransportError> {
        let port = serialport::new(path, 115_200)
            .timeout(Duration::from_millis(100))
            .open_native()
            .map_err(|e| map_open_error(path, e))?;
        // Drop whatever a previous session left in the kernel buffers.
        let _ = port.clear(serialport::ClearBuffer::All);
        Ok(SerialTransport {
            port,
            path: path.to_string(),
        })
    }
}

fn map_open_error(path: &str, err: serialport::Error) -> TransportError {
    let path = path.to_string();
    match err.kind {
        ErrorKind::Io(std::io::ErrorKind::NotFound) => TransportError::NotFound { path },
        ErrorKind::Io(std::io::ErrorKind::PermissionDenied) => {
            TransportError::PermissionDenied { path }
        }
        // serialport reports EBUSY (TIOCEXCL) and a held flock as NoDevice.
        ErrorKind::NoDevice => TransportError::Busy {
            path,
            hint: MODEM_MANAGER_HINT,
        },
        _ => TransportError::Io(std::io::Error::other(format!(
            "cannot open {path:?} as a serial port: {}",
            err.description
        ))),
    }
}

impl Transport for SerialTransport {
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        fd::read_timeout(self.port.as_raw_fd(), buf, timeout)
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        fd::write_all_timeout(
            self.port.as_raw_fd(),
            bytes,
            WRITE_TIMEOUT,
            fd::WriteKind::File,
        )
    }

    fn describe(&self) -> String {
        self.path.clone()
    }
}
