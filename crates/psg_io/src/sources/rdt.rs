//! ATI Raw Data Transfer (RDT) over UDP: the Axia80's streaming protocol
//! (ATI manuals 9610-05 / 9620-05; docs/hardware.md §4). Pure codec, no I/O.
//!
//! Everything on the wire is **big-endian**. The host sends an 8-byte request
//! to UDP port 49152; the sensor answers with 36-byte records, one per packet
//! in real-time mode, several back to back in buffered mode.
//!
//! ```text
//! request: u16 header 0x1234 | u16 command | u32 sample_count (0 = infinite)
//! record:  u32 rdt_sequence | u32 ft_sequence | u32 status | i32 Fx Fy Fz Tx Ty Tz (counts)
//! ```

/// The sensor's default RDT port.
pub const RDT_PORT: u16 = 49152;
/// First two bytes of every request.
pub const REQUEST_HEADER: u16 = 0x1234;
/// Size of a request datagram.
pub const REQUEST_LEN: usize = 8;
/// Size of one record.
pub const RECORD_LEN: usize = 36;
/// The emulator's default ADC rate (the Axia80's fastest; `ft_sequence` counts at this rate).
pub const DEFAULT_ADC_RATE_HZ: f64 = 7912.0;
/// Status bit 30: the sensing range is exceeded (Fxy+Tz or Fz+Txy above 105 %).
pub const STATUS_OVERLOAD: u32 = 1 << 30;

/// What a request asks the sensor to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RdtCommand {
    /// 0x0000: stop streaming.
    Stop,
    /// 0x0002: stream, one record per packet.
    RealTime,
    /// 0x0003: stream, several records per packet.
    Buffered,
    /// 0x0041: reset the threshold latch (Net F/T; accepted, no effect here).
    ResetThresholdLatch,
    /// 0x0042: software bias: the current load becomes the zero.
    Bias,
}

impl RdtCommand {
    /// The command's code on the wire.
    pub fn code(self) -> u16 {
        match self {
            RdtCommand::Stop => 0x0000,
            RdtCommand::RealTime => 0x0002,
            RdtCommand::Buffered => 0x0003,
            RdtCommand::ResetThresholdLatch => 0x0041,
            RdtCommand::Bias => 0x0042,
        }
    }

    /// The command a wire code names, if any.
    pub fn from_code(code: u16) -> Option<Self> {
        Some(match code {
            0x0000 => RdtCommand::Stop,
            0x0002 => RdtCommand::RealTime,
            0x0003 => RdtCommand::Buffered,
            0x0041 => RdtCommand::ResetThresholdLatch,
            0x0042 => RdtCommand::Bias,
            _ => return None,
        })
    }
}

/// Why an RDT datagram was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RdtError {
    /// A request that is not exactly 8 bytes.
    #[error("RDT request of {len} bytes (expected 8)")]
    RequestLength { len: usize },
    /// A request whose first u16 is not 0x1234.
    #[error("RDT request header {0:#06x} (expected 0x1234)")]
    Header(u16),
    /// A request with a command code RDT does not define.
    #[error("unknown RDT command {0:#06x}")]
    UnknownCommand(u16),
    /// A record packet that is empty or not a whole number of 36-byte records.
    #[error("RDT packet of {len} bytes is not a whole number of 36-byte records")]
    RecordLength { len: usize },
}

/// One host-to-sensor request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RdtRequest {
    /// What to do.
    pub command: RdtCommand,
    /// How many records to send; 0 streams until the next request.
    pub sample_count: u32,
}

impl RdtRequest {
    /// The request's 8 bytes.
    pub fn encode(&self) -> [u8; REQUEST_LEN] {
        let mut out = [0u8; REQUEST_LEN];
        out[0..2].copy_from_slice(&REQUEST_HEADER.to_be_bytes());
        out[2..4].copy_from_slice(&self.command.code().to_be_bytes());
        out[4..8].copy_from_slice(&self.sample_count.to_be_bytes());
        out
    }

    /// Parse a request datagram (exactly 8 bytes, header 0x1234, known command).
    pub fn decode(bytes: &[u8]) -> Result<Self, RdtError> {
        if bytes.len() != REQUEST_LEN {
            return Err(RdtError::RequestLength { len: bytes.len() });
        }
        let header = u16::from_be_bytes([bytes[0], bytes[1]]);
        if header != REQUEST_HEADER {
            return Err(RdtError::Header(header));
        }
        let code = u16::from_be_bytes([bytes[2], bytes[3]]);
        let command = RdtCommand::from_code(code).ok_or(RdtError::UnknownCommand(code))?;
        let sample_count = u32::from_be_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]);
        Ok(RdtRequest {
            command,
            sample_count,
        })
    }
}

/// One sensor-to-host record, in raw counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RdtRecord {
    /// 1 for the first record after each request, +1 per record, wraps at 2^32-1; gaps = lost packets.
    pub rdt_sequence: u32,
    /// The sensor's internal sample counter since power-up (its ADC clock).
    pub ft_sequence: u32,
    /// Status word; see [`STATUS_OVERLOAD`].
    pub status: u32,
    /// Fx, Fy, Fz, Tx, Ty, Tz in counts (divide by counts-per-force / -torque).
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// The record's 36 bytes.
    pub fn encode(&self) -> [u8; RECORD_LEN] {
        let mut out = [0u8; RECORD_LEN];
        out[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        out[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        out[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            out[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        out
    }

    /// Parse exactly one 36-byte record.
    pub fn decode(bytes: &[u8]) -> Result<Self, RdtError> {
        if bytes.len() != RECORD_LEN {
            return Err(RdtError::RecordLength { len: bytes.len() });
        }
        let word = |i: usize| {
            [
                bytes[4 * i],
                bytes[4 * i + 1],
                bytes[4 * i + 2],
                bytes[4 * i + 3],
            ]
        };
        let mut counts = [0i32; 6];
        for (k, c) in counts.iter_mut().enumerate() {
            *c = i32::from_be_bytes(word(3 + k));
        }
        Ok(RdtRecord {
            rdt_sequence: u32::from_be_bytes(word(0)),
            ft_sequence: u32::from_be_bytes(word(1)),
            status: u32::from_be_bytes(word(2)),
            counts,
        })
    }

    /// True when the sensing range is exceeded (status bit 30).
    pub fn overloaded(&self) -> bool {
        self.status & STATUS_OVERLOAD != 0
    }
}

/// Parse a record datagram: one record (real-time mode) or several (buffered
/// mode). The whole packet is rejected unless it is a non-empty multiple of 36 bytes.
pub fn decode_records(packet: &[u8]) -> Result<Vec<RdtRecord>, RdtError> {
    if packet.is_empty() || packet.len() % RECORD_LEN != 0 {
        return Err(RdtError::RecordLength { len: packet.len() });
    }
    packet
        .chunks_exact(RECORD_LEN)
        .map(RdtRecord::decode)
        .collect()
}

/// Counts-per-unit of one sensor calibration: F = counts / cpf, T = counts / cpt.
/// Read the real values from the sensor (`netftcalapi.xml`: calcpf, calcpt).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RdtScale {
    /// Counts per newton.
    pub counts_per_force: f64,
    /// Counts per newton-metre.
    pub counts_per_torque: f64,
}

impl Default for RdtScale {
    /// The manual's example calibration: 1,000,000 counts per N and per N·m.
    fn default() -> Self {
        RdtScale {
            counts_per_force: 1_000_000.0,
            counts_per_torque: 1_000_000.0,
        }
    }
}

impl RdtScale {
    /// Forces (N) and torques (N·m) of a record: `[Fx, Fy, Fz, Tx, Ty, Tz]`.
    pub fn to_wrench(&self, counts: &[i32; 6]) -> [f64; 6] {
        super::counts_to_wrench(counts, self.counts_per_force, self.counts_per_torque)
    }

    /// Counts of a wrench, rounded and saturated to the i32 range (a non-finite value gives 0).
    pub fn to_counts(&self, force_n: &[f64; 3], torque_nm: &[f64; 3]) -> [i32; 6] {
        super::wrench_to_counts(
            force_n,
            torque_nm,
            self.counts_per_force,
            self.counts_per_torque,
        )
        .map(|c| c as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_round_trips_and_checks_header_and_command() {
        let req = RdtRequest {
            command: RdtCommand::RealTime,
            sample_count: 0,
        };
        assert_eq!(req.encode(), [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0]);
        assert_eq!(RdtRequest::decode(&req.encode()), Ok(req));
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x35, 0, 2, 0, 0, 0, 0]),
            Err(RdtError::Header(0x1235))
        );
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x34, 0, 7, 0, 0, 0, 0]),
            Err(RdtError::UnknownCommand(7))
        );
        assert_eq!(
            RdtRequest::decode(&[0x12, 0x34, 0, 2]),
            Err(RdtError::RequestLength { len: 4 })
        );
    }

    #[test]
    fn scale_round_trips_and_saturates() {
        let scale = RdtScale::default();
        let counts = scale.to_counts(&[1.5, -2.25, 900.0], &[0.001, -20.0, 0.0]);
        assert_eq!(
            counts,
            [1_500_000, -2_250_000, 900_000_000, 1_000, -20_000_000, 0]
        );
        assert_eq!(
            scale.to_wrench(&counts),
            [1.5, -2.25, 900.0, 0.001, -20.0, 0.0]
        );
        assert_eq!(
            scale.to_counts(&[1e9, f64::NAN, -1e9], &[0.0; 3])[..3],
            [i32::MAX, 0, i32::MIN]
        );
    }
}
