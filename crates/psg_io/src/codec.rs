//! Chunk-fed stream decoder: bytes in, frames out, with error counters.
//!
//! Bytes may arrive split anywhere, many frames per read, garbage between.
//! The decoder never panics, never allocates, resynchronises at the next
//! `0x00` and counts what it dropped. Feeding a stream in any split gives the
//! same frames and the same [`DecoderStats`] as feeding it whole.
use crate::protocol::FrameError;
use crate::protocol::{cobs_decode_terminated, Frame, Header, DELIMITER, MAX_ENCODED, MAX_WIRE};
use crate::sequence::{SeqOrder, SequenceCounter};

/// Counters since the decoder was created.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct DecoderStats {
    /// Valid frames delivered.
    pub frames: u64,
    /// Bytes fed, delimiters and garbage included.
    pub bytes: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Rejected frames other than CRC errors: bad COBS, bad length, version,
    /// type or payload, and runs of more than 63 bytes without a delimiter.
    pub malformed: u64,
    /// Forward jumps of `seq` by more than one (mod 2^16): see [`crate::sequence`].
    pub seq_gaps: u64,
    /// Frames missing according to `seq`: numbers jumped over that did not
    /// arrive late. A duplicate or a reordered frame is not missing.
    pub dropped_frames: u64,
    /// Valid frames whose `seq` had already arrived.
    pub duplicates: u64,
    /// Valid frames that arrived after a higher `seq`.
    pub reordered: u64,
}

/// What the decoder saw between two delimiters (for receivers that react to errors).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeEvent {
    /// A valid frame.
    Frame(Frame),
    /// A rejected frame. `header` is `Some` when the CRC was valid, so the
    /// sender's `seq` and type byte can be trusted (a device NACKs these).
    Rejected {
        error: FrameError,
        header: Option<Header>,
    },
}

/// The chunk-fed decoder. One per byte stream (per direction).
#[derive(Clone, Debug)]
pub struct StreamDecoder {
    /// Bytes of a frame whose delimiter has not arrived yet.
    pending: [u8; MAX_ENCODED],
    pending_len: usize,
    /// More than MAX_ENCODED bytes since the last delimiter: drop until the next one.
    discarding: bool,
    sequence: SequenceCounter,
    last_order: Option<SeqOrder>,
    stats: DecoderStats,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamDecoder {
    pub fn new() -> Self {
        StreamDecoder {
            pending: [0; MAX_ENCODED],
            pending_len: 0,
            discarding: false,
            sequence: SequenceCounter::new(16),
            last_order: None,
            stats: DecoderStats::default(),
        }
    }

    /// Feeds one chunk; calls `on_frame` for every valid frame completed by it.
    pub fn feed<F: FnMut(Frame)>(&mut self, chunk: &[u8], mut on_frame: F) {
        self.feed_events(chunk, |ev| {
            if let DecodeEvent::Frame(f) = ev {
                on_frame(f)
            }
        });
    }

    /// Like [`feed`](Self::feed), but also reports every rejected frame.
    pub fn feed_events<F: FnMut(DecodeEvent)>(&mut self, chunk: &[u8], mut on_event: F) {
        self.stats.bytes += chunk.len() as u64;
        let mut rest = chunk;
        while let Some(i) = memchr::memchr(DELIMITER, rest) {
            // `terminated` keeps its delimiter: corncobs decodes up to it, no copy needed.
            let (terminated, after) = rest.split_at(i + 1);
            rest = after;
            if self.discarding {
                // The overlong run ends here; it was counted when it overflowed.
                self.discarding = false;
                self.pending_len = 0;
            } else if self.pending_len == 0 {
                // Fast path: the whole frame is inside this chunk.
                self.process(terminated, &mut on_event);
            } else {
                let (n, m) = (self.pending_len, terminated.len());
                self.pending_len = 0;
                if n + m > MAX_WIRE {
                    self.stats.malformed += 1;
                    on_event(DecodeEvent::Rejected {
                        error: FrameError::TooLong { len: n + m - 1 },
                        header: None,
                    });
                } else {
                    let mut joined = [0u8; MAX_WIRE];
                    joined[..n].copy_from_slice(&self.pending[..n]);
                    joined[n..n + m].copy_from_slice(terminated);
                    self.process(&joined[..n + m], &mut on_event);
                }
            }
        }
        // No delimiter in the rest: keep it for the next chunk.
        if !self.discarding && !rest.is_empty() {
            let n = self.pending_len;
            if n + rest.len() > MAX_ENCODED {
                self.discarding = true;
                self.pending_len = 0;
                self.stats.malformed += 1;
                on_event(DecodeEvent::Rejected {
                    error: FrameError::TooLong {
                        len: n + rest.len(),
                    },
                    header: None,
                });
            } else {
                self.pending[n..n + rest.len()].copy_from_slice(rest);
                self.pending_len = n + rest.len();
            }
        }
    }

    /// Decodes one segment that ends in its delimiter (a lone delimiter is idle fill, skipped).
    fn process<F: FnMut(DecodeEvent)>(&mut self, terminated: &[u8], on_event: &mut F) {
        if terminated.len() <= 1 {
            return;
        }
        if terminated.len() > MAX_WIRE {
            self.stats.malformed += 1;
            on_event(DecodeEvent::Rejected {
                error: FrameError::TooLong {
                    len: terminated.len() - 1,
                },
                header: None,
            });
            return;
        }
        let mut raw = [0u8; MAX_WIRE];
        let (error, header) = match cobs_decode_terminated(terminated, &mut raw) {
            Err(e) => (e, None),
            Ok(n) => match Frame::from_raw(&raw[..n]) {
                Ok(frame) => {
                    self.stats.frames += 1;
                    self.track_seq(frame.seq);
                    on_event(DecodeEvent::Frame(frame));
                    return;
                }
                // Only a CRC-valid frame has a header worth trusting.
                Err(e) => (e, Header::parse_checked(&raw[..n])),
            },
        };
        if error.is_crc() {
            self.stats.crc_errors += 1;
        } else {
            self.stats.malformed += 1;
        }
        on_event(DecodeEvent::Rejected { error, header });
    }

    fn track_seq(&mut self, seq: u16) {
        self.last_order = Some(self.sequence.observe(u64::from(seq)));
        let s = self.sequence.stats();
        self.stats.seq_gaps = s.gaps;
        self.stats.dropped_frames = s.missing;
        self.stats.duplicates = s.duplicates;
        self.stats.reordered = s.reordered;
    }

    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// How the newest valid frame's `seq` related to the ones before it
    /// (`None` before the first): a receiver keeps only frames that
    /// [`SeqOrder::is_newest`].
    pub fn last_order(&self) -> Option<SeqOrder> {
        self.last_order
    }

    /// Forgets the last `seq` (after a reconnect or device reset), so the next
    /// frame does not count as a gap. Counters are kept.
    pub fn reset_seq(&mut self) {
        self.sequence.reset();
    }

    /// Drops a partially received frame (e.g. after a transport reconnect).
    pub fn clear_pending(&mut self) {
        self.pending_len = 0;
        self.discarding = false;
    }

    /// Bytes held of a frame whose delimiter has not arrived.
    pub fn pending_len(&self) -> usize {
        self.pending_len
    }
}
