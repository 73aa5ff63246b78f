//! The socketcand ASCII protocol (linux-can/socketcand), server side, as
//! python-can's stock `socketcand` interface speaks it (docs/hardware.md §7):
//!
//! ```text
//! server: < hi >                 client: < open can0 >   server: < ok >
//!                                client: < rawmode >     server: < ok >
//! client: < send 100 1 2 >       (id hex, length hex, bytes hex, not zero-padded)
//! server: < frame 105 12.345678 0A0B0C0D0E0F1011 >   (3 hex digits = standard id, 8 = extended)
//! ```
//! Pure codec: a splitter for the byte stream and the message formats.

/// Why a client message was rejected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SocketcandError {
    /// A `< send ... >` whose id, length or bytes do not parse or disagree.
    #[error("bad socketcand send {0:?}")]
    BadSend(String),
    /// Something that is not `< ... >`.
    #[error("bad socketcand message {0:?}")]
    BadMessage(String),
}

/// One client message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ClientMessage {
    /// `< open BUS >`.
    Open(String),
    /// `< rawmode >`.
    RawMode,
    /// `< send ID LEN B0 .. >`: a frame to put on the bus.
    Send {
        id: u32,
        extended: bool,
        data: Vec<u8>,
    },
    /// Any other command (bcmmode, echo, ...), by its words.
    Other(Vec<String>),
}

/// Splits the TCP byte stream into `< ... >` messages.
#[derive(Clone, Debug, Default)]
pub struct MessageSplitter {
    buf: Vec<u8>,
    /// Bytes outside any `< >` that were thrown away.
    pub discarded: u64,
}

/// Longest message kept while waiting for its `>`; beyond that it is garbage.
const MAX_MESSAGE: usize = 512;

impl MessageSplitter {
    /// Add received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete message, without its angle brackets, trimmed.
    pub fn next_message(&mut self) -> Option<String> {
        let Some(start) = self.buf.iter().position(|&b| b == b'<') else {
            self.discarded += self.buf.len() as u64;
            self.buf.clear();
            return None;
        };
        self.discarded += start as u64;
        self.buf.drain(..start);
        match self.buf.iter().position(|&b| b == b'>') {
            Some(end) => {
                let body: Vec<u8> = self.buf.drain(..=end).collect();
                Some(
                    String::from_utf8_lossy(&body[1..body.len() - 1])
                        .trim()
                        .to_string(),
                )
            }
            None if self.buf.len() > MAX_MESSAGE => {
                self.discarded += self.buf.len() as u64;
                self.buf.clear();
                None
            }
            None => None,
        }
    }
}

/// Parse the inside of one client message.
pub fn parse_client_message(body: &str) -> Result<ClientMessage, SocketcandError> {
    let words: Vec<&str> = body.split_whitespace().collect();
    match words.as_slice() {
        ["open", bus] => Ok(ClientMessage::Open(bus.to_string())),
        ["rawmode"] => Ok(ClientMessage::RawMode),
        ["send", id, len, bytes @ ..] => {
            let bad = || SocketcandError::BadSend(body.to_string());
            let extended = id.len() > 3;
            let id = u32::from_str_radix(id, 16).map_err(|_| bad())?;
            let len = usize::from_str_radix(len, 16).map_err(|_| bad())?;
            let data = bytes
                .iter()
                .map(|b| u8::from_str_radix(b, 16).map_err(|_| bad()))
                .collect::<Result<Vec<_>, _>>()?;
            if data.len() != len || len > 8 || id > if extended { 0x1FFF_FFFF } else { 0x7FF } {
                return Err(bad());
            }
            Ok(ClientMessage::Send { id, extended, data })
        }
        [] => Err(SocketcandError::BadMessage(body.to_string())),
        other => Ok(ClientMessage::Other(
            other.iter().map(|w| w.to_string()).collect(),
        )),
    }
}

/// A received-frame message: `< frame ID SEC.USEC DATA >`.
pub fn format_frame(id: u32, extended: bool, t_s: f64, data: &[u8]) -> String {
    let id = if extended {
        format!("{:08X}", id & 0x1FFF_FFFF)
    } else {
        format!("{:03X}", id & 0x7FF)
    };
    let t = t_s.max(0.0);
    let (sec, usec) = (
        t.trunc() as u64,
        ((t.fract() * 1e6).round() as u64).min(999_999),
    );
    let hex: String = data.iter().map(|b| format!("{b:02X}")).collect();
    format!("< frame {id} {sec}.{usec:06} {hex} >")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitter_handles_fragments_and_garbage() {
        let mut s = MessageSplitter::default();
        s.push(b"xx< open ca");
        assert_eq!(s.next_message(), None);
        s.push(b"n0 >< rawmode >");
        assert_eq!(s.next_message().as_deref(), Some("open can0"));
        assert_eq!(s.next_message().as_deref(), Some("rawmode"));
        assert_eq!(s.next_message(), None);
        assert_eq!(s.discarded, 2);
    }

    #[test]
    fn send_is_parsed_as_python_can_writes_it() {
        // python-can: f"< send {id:03X} {len:X} {' '.join(f'{x:x}' for x in data)} >"
        assert_eq!(
            parse_client_message("send 100 1 2"),
            Ok(ClientMessage::Send {
                id: 0x100,
                extended: false,
                data: vec![2]
            })
        );
        assert_eq!(
            parse_client_message("send 00000100 2 a ff"),
            Ok(ClientMessage::Send {
                id: 0x100,
                extended: true,
                data: vec![0xa, 0xff]
            })
        );
        assert!(
            parse_client_message("send 100 2 2").is_err(),
            "length disagrees"
        );
        assert!(
            parse_client_message("send 800 0").is_err(),
            "standard id above 0x7FF"
        );
        assert!(parse_client_message("send 1zz 1 2").is_err());
    }

    #[test]
    fn frame_format_matches_socketcand() {
        assert_eq!(
            format_frame(0x105, false, 12.5, &[0x0A, 0xFF]),
            "< frame 105 12.500000 0AFF >"
        );
        assert_eq!(
            format_frame(0x105, true, 0.0, &[1]),
            "< frame 00000105 0.000000 01 >"
        );
    }
}
