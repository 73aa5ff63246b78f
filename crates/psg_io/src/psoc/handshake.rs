//! The GET_INFO exchange that opens a session.
use std::time::Duration;

use crate::clock::Clock;
use crate::codec::StreamDecoder;
use crate::protocol::{Frame, Info, Message};
use crate::transport::Transport;

use super::error::PsocError;

/// The GET_INFO exchange before a session exists.
pub(super) struct Handshake {
    pub(super) port: String,
    pub(super) transport: Box<dyn Transport>,
    pub(super) decoder: StreamDecoder,
    pub(super) tx_seq: u16,
}

impl Handshake {
    pub(super) fn get_info(
        &mut self,
        clock: &dyn Clock,
        timeout: Duration,
    ) -> Result<Info, PsocError> {
        let start = clock.now_ns();
        let wire = Frame::new(self.tx_seq, (start / 1000) as u32, Message::GetInfo).to_wire();
        self.transport.write_all(&wire)?;
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let deadline = start + timeout.as_nanos() as u64;
        let mut buf = [0u8; 1024];
        loop {
            let now = clock.now_ns();
            if now >= deadline {
                return Err(PsocError::Timeout {
                    port: self.port.clone(),
                    what: "GET_INFO",
                    after: timeout,
                });
            }
            let slice = if clock.is_virtual() {
                Duration::ZERO
            } else {
                Duration::from_nanos(deadline - now).min(Duration::from_millis(50))
            };
            let n = self.transport.read(&mut buf, slice)?;
            let mut info = None;
            self.decoder.feed(&buf[..n], |frame| {
                if let Message::Info(i) = frame.msg {
                    info = Some(i);
                }
            });
            if let Some(info) = info {
                if info.protocol_version != crate::protocol::VERSION {
                    return Err(PsocError::Protocol {
                        port: self.port.clone(),
                        detail: format!(
                            "board speaks protocol v{}, this host v1",
                            info.protocol_version
                        ),
                    });
                }
                return Ok(info);
            }
            if n == 0 && clock.is_virtual() {
                clock.sleep_until(now + 1_000_000);
            }
        }
    }
}
