//! Protocol v1 between host and PSoC: frame layout, messages, CRC and COBS.
//!
//! Pure data and byte layout, no I/O. The contract is docs/protocol.md; this
//! file is its executable form. Decoding ([`Frame::from_raw`]) never allocates.
//!
//! Raw frame: `[version u8][type u8][seq u16][t_us u32][payload 0..=52][crc16]`,
//! little-endian, then COBS-encoded and terminated by one `0x00`.
use crc::{Crc, Table, CRC_16_IBM_3740};

/// Protocol version carried in byte 0 of every frame.
pub const VERSION: u8 = 1;
/// Most channels any board may report (the gripper has 3).
pub const MAX_CHANNELS: usize = 6;
/// version + type + seq + t_us.
pub const HEADER_LEN: usize = 8;
/// CRC trailer length.
pub const CRC_LEN: usize = 2;
/// Longest payload: SAMPLE with 6 channels (4 + 8·6).
pub const MAX_PAYLOAD: usize = 52;
/// Shortest raw frame: header + CRC, no payload.
pub const MIN_RAW: usize = HEADER_LEN + CRC_LEN;
/// Longest raw (pre-COBS) frame: header + payload + CRC.
pub const MAX_RAW: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
/// Longest COBS-encoded frame without its delimiter (one overhead byte per 254).
pub const MAX_ENCODED: usize = MAX_RAW + 1;
/// Longest frame on the wire: encoded + the `0x00` delimiter. Fits one 64-byte USB packet.
pub const MAX_WIRE: usize = MAX_ENCODED + 1;
/// The frame delimiter.
pub const DELIMITER: u8 = 0x00;
/// Length of the INFO payload.
pub const INFO_LEN: usize = 24;

// Slice-by-16 tables: the CRC is the hottest loop of stream decoding.
static CRC16: Crc<u16, Table<16>> = Crc::<u16, Table<16>>::new(&CRC_16_IBM_3740);

/// CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF, no reflection, xorout 0): check("123456789") = 0x29B1.
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// Message type, byte 1 of every frame. Host→device types are `0x01..=0x06`,
/// device→host types have the top bit set.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MsgType {
    GetInfo = 0x01,
    Start = 0x02,
    Stop = 0x03,
    SetDuty = 0x04,
    Heartbeat = 0x05,
    Vent = 0x06,
    Info = 0x81,
    Sample = 0x82,
    Ack = 0x83,
    Nack = 0x84,
    Fault = 0x85,
}

impl MsgType {
    /// Every v1 type, in numeric order.
    pub const ALL: [MsgType; 11] = [
        MsgType::GetInfo,
        MsgType::Start,
        MsgType::Stop,
        MsgType::SetDuty,
        MsgType::Heartbeat,
        MsgType::Vent,
        MsgType::Info,
        MsgType::Sample,
        MsgType::Ack,
        MsgType::Nack,
        MsgType::Fault,
    ];

    /// True for the commands a host sends (`0x01..=0x06`).
    pub fn is_host_to_device(self) -> bool {
        (self as u8) & 0x80 == 0
    }

    /// The protocol's upper-case name (`"SET_DUTY"`), as in docs/protocol.md.
    pub fn name(self) -> &'static str {
        match self {
            MsgType::GetInfo => "GET_INFO",
            MsgType::Start => "START",
            MsgType::Stop => "STOP",
            MsgType::SetDuty => "SET_DUTY",
            MsgType::Heartbeat => "HEARTBEAT",
            MsgType::Vent => "VENT",
            MsgType::Info => "INFO",
            MsgType::Sample => "SAMPLE",
            MsgType::Ack => "ACK",
            MsgType::Nack => "NACK",
            MsgType::Fault => "FAULT",
        }
    }
}

impl TryFrom<u8> for MsgType {
    type Error = FrameError;
    fn try_from(b: u8) -> Result<Self, FrameError> {
        MsgType::ALL
            .into_iter()
            .find(|t| *t as u8 == b)
            .ok_or(FrameError::UnknownType(b))
    }
}

/// INFO payload (24 bytes): what the host needs to interpret SAMPLE counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Info {
    /// Firmware version major, minor, patch.
    pub fw_version: [u8; 3],
    /// Protocol version the firmware implements (1).
    pub protocol_version: u8,
    /// ADC resolution in bits (12 on the PSoC SAR ADC).
    pub adc_bits: u8,
    /// PWM resolution in bits (16).
    pub pwm_bits: u8,
    /// Channel count N (3 for the gripper, at most 6).
    pub n_channels: u8,
    /// ADC full scale in mV: volts = counts / (2^adc_bits − 1) · vref.
    pub adc_vref_mv: u16,
    /// Supply volts = ADC volts of the supply channel · this / 1000.
    pub supply_divider_milli: u16,
    /// Regulator command voltage at 100 % duty, in mV.
    pub pwm_high_mv: u16,
    /// Highest START rate the firmware accepts.
    pub max_rate_hz: u16,
    /// Device watchdog timeout.
    pub watchdog_ms: u16,
    /// Pressure ADC reading that trips OVERPRESSURE.
    pub overpressure_counts: u16,
    /// Board serial number.
    pub serial: u32,
}

impl Info {
    /// ADC counts → volts at the ADC pin.
    pub fn counts_to_volts(&self, counts: u16) -> f64 {
        let full = ((1u32 << self.adc_bits.min(16)) - 1).max(1) as f64;
        f64::from(counts) / full * f64::from(self.adc_vref_mv) / 1000.0
    }

    /// Supply channel counts → supply volts (undoing the supply divider).
    pub fn supply_volts(&self, counts: u16) -> f64 {
        self.counts_to_volts(counts) * f64::from(self.supply_divider_milli) / 1000.0
    }

    /// Highest ADC reading (`2^adc_bits − 1`): a reading there is at the rail.
    pub fn adc_max_counts(&self) -> u16 {
        ((1u32 << self.adc_bits.min(16)) - 1) as u16
    }

    /// Command voltage at 100 % duty, volts.
    pub fn pwm_high_volts(&self) -> f64 {
        f64::from(self.pwm_high_mv) / 1000.0
    }
}

/// Bits of [`RawSample::flags`].
pub mod sample_flags {
    /// Duties are forced to 0 (VENT, watchdog or overpressure).
    pub const VENTED: u8 = 1;
    /// The watchdog tripped since the previous SAMPLE.
    pub const WATCHDOG: u8 = 2;
    /// The ADC reported a fault; counts of this sample are suspect.
    pub const ADC_FAULT: u8 = 4;
    /// A pressure channel is above `overpressure_counts`.
    pub const OVERPRESSURE: u8 = 8;
}

/// SAMPLE payload: raw ADC counts and applied duties. Entries `>= n_channels` are 0
/// (they are not on the wire; a decoder leaves them 0, an encoder ignores them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub struct RawSample {
    pub n_channels: u8,
    /// [`sample_flags`] bits.
    pub flags: u8,
    /// Supply channel counts (through the supply divider).
    pub supply: u16,
    /// MPXH6400A output counts.
    pub pressure: [u16; MAX_CHANNELS],
    /// Flex divider output counts.
    pub flex: [u16; MAX_CHANNELS],
    /// ITV1030 monitor output counts (1–5 V).
    pub monitor: [u16; MAX_CHANNELS],
    /// Duty actually applied, 0 = 0 %, 65535 = 100 %.
    pub duty: [u16; MAX_CHANNELS],
}

impl RawSample {
    /// The number of channels as a usize, capped at [`MAX_CHANNELS`].
    pub fn channels(&self) -> usize {
        usize::from(self.n_channels).min(MAX_CHANNELS)
    }
}

/// SET_DUTY payload: one 16-bit duty per channel (0 = 0 %, 65535 = 100 %).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Duties {
    pub n_channels: u8,
    /// Entries `>= n_channels` are 0.
    pub duty: [u16; MAX_CHANNELS],
}

impl Duties {
    /// Duties for `duty.len()` channels (1..=6).
    pub fn new(duty: &[u16]) -> Result<Duties, FrameError> {
        if duty.is_empty() || duty.len() > MAX_CHANNELS {
            return Err(FrameError::InvalidField {
                msg_type: MsgType::SetDuty,
                field: "n_channels",
                value: duty.len() as u32,
            });
        }
        let mut d = [0u16; MAX_CHANNELS];
        d[..duty.len()].copy_from_slice(duty);
        Ok(Duties {
            n_channels: duty.len() as u8,
            duty: d,
        })
    }

    /// The duties actually carried (the first `n_channels`).
    pub fn as_slice(&self) -> &[u16] {
        &self.duty[..usize::from(self.n_channels).min(MAX_CHANNELS)]
    }
}

/// NACK error codes (docs/protocol.md 3.3).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NackCode {
    UnknownType = 1,
    BadLength = 2,
    BadArgument = 3,
    BadVersion = 4,
    Busy = 5,
}

impl TryFrom<u8> for NackCode {
    type Error = FrameError;
    fn try_from(b: u8) -> Result<Self, FrameError> {
        Ok(match b {
            1 => NackCode::UnknownType,
            2 => NackCode::BadLength,
            3 => NackCode::BadArgument,
            4 => NackCode::BadVersion,
            5 => NackCode::Busy,
            _ => {
                return Err(FrameError::InvalidField {
                    msg_type: MsgType::Nack,
                    field: "error",
                    value: b.into(),
                })
            }
        })
    }
}

/// FAULT codes (docs/protocol.md 3.4).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultCode {
    WatchdogVented = 1,
    Overpressure = 2,
    AdcFault = 3,
    SupplyOutOfRange = 4,
}

impl TryFrom<u8> for FaultCode {
    type Error = FrameError;
    fn try_from(b: u8) -> Result<Self, FrameError> {
        Ok(match b {
            1 => FaultCode::WatchdogVented,
            2 => FaultCode::Overpressure,
            3 => FaultCode::AdcFault,
            4 => FaultCode::SupplyOutOfRange,
            _ => {
                return Err(FrameError::InvalidField {
                    msg_type: MsgType::Fault,
                    field: "code",
                    value: b.into(),
                })
            }
        })
    }
}

/// `FAULT.channel` value meaning "all channels / not channel specific".
pub const FAULT_ALL_CHANNELS: u8 = 0xFF;

/// One decoded message (the payload interpreted by type).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Message {
    GetInfo,
    Start {
        rate_hz: u16,
    },
    Stop,
    SetDuty(Duties),
    Heartbeat,
    Vent,
    Info(Info),
    Sample(RawSample),
    /// `seq`/`msg_type` of the acknowledged host frame.
    Ack {
        seq: u16,
        msg_type: u8,
    },
    /// `seq`/`msg_type` of the refused host frame (the type byte as received, so
    /// an unknown type can be echoed).
    Nack {
        seq: u16,
        msg_type: u8,
        code: NackCode,
    },
    /// `channel` is [`FAULT_ALL_CHANNELS`] when not channel specific.
    Fault {
        code: FaultCode,
        channel: u8,
        detail: u16,
    },
}

impl Message {
    pub fn msg_type(&self) -> MsgType {
        match self {
            Message::GetInfo => MsgType::GetInfo,
            Message::Start { .. } => MsgType::Start,
            Message::Stop => MsgType::Stop,
            Message::SetDuty(_) => MsgType::SetDuty,
            Message::Heartbeat => MsgType::Heartbeat,
            Message::Vent => MsgType::Vent,
            Message::Info(_) => MsgType::Info,
            Message::Sample(_) => MsgType::Sample,
            Message::Ack { .. } => MsgType::Ack,
            Message::Nack { .. } => MsgType::Nack,
            Message::Fault { .. } => MsgType::Fault,
        }
    }

    /// Writes the payload into `out` (at least [`MAX_PAYLOAD`] long) and returns its length.
    /// Channel counts above [`MAX_CHANNELS`] are capped (construct with [`Duties::new`]).
    fn write_payload(&self, out: &mut [u8]) -> usize {
        let mut w = Writer { buf: out, pos: 0 };
        match self {
            Message::GetInfo | Message::Stop | Message::Heartbeat | Message::Vent => {}
            Message::Start { rate_hz } => w.u16(*rate_hz),
            Message::SetDuty(d) => d.as_slice().iter().for_each(|&x| w.u16(x)),
            Message::Info(i) => {
                w.bytes(&i.fw_version);
                w.u8(i.protocol_version);
                w.u8(i.adc_bits);
                w.u8(i.pwm_bits);
                w.u8(i.n_channels);
                w.u8(0); // reserved
                for v in [
                    i.adc_vref_mv,
                    i.supply_divider_milli,
                    i.pwm_high_mv,
                    i.max_rate_hz,
                    i.watchdog_ms,
                    i.overpressure_counts,
                ] {
                    w.u16(v);
                }
                w.u32(i.serial);
            }
            Message::Sample(s) => {
                let n = s.channels();
                w.u8(n as u8);
                w.u8(s.flags);
                w.u16(s.supply);
                for arr in [&s.pressure, &s.flex, &s.monitor, &s.duty] {
                    arr[..n].iter().for_each(|&x| w.u16(x));
                }
            }
            Message::Ack { seq, msg_type } => {
                w.u16(*seq);
                w.u8(*msg_type);
            }
            Message::Nack {
                seq,
                msg_type,
                code,
            } => {
                w.u16(*seq);
                w.u8(*msg_type);
                w.u8(*code as u8);
            }
            Message::Fault {
                code,
                channel,
                detail,
            } => {
                w.u8(*code as u8);
                w.u8(*channel);
                w.u16(*detail);
            }
        }
        w.pos
    }

    /// Interprets `p` as the payload of `msg_type`.
    fn parse_payload(msg_type: MsgType, p: &[u8]) -> Result<Message, FrameError> {
        let bad_len = || FrameError::PayloadLength {
            msg_type,
            len: p.len(),
        };
        let want = |n: usize| if p.len() == n { Ok(()) } else { Err(bad_len()) };
        let u16_at = |i: usize| u16::from_le_bytes([p[i], p[i + 1]]);
        Ok(match msg_type {
            MsgType::GetInfo => want(0).map(|_| Message::GetInfo)?,
            MsgType::Stop => want(0).map(|_| Message::Stop)?,
            MsgType::Heartbeat => want(0).map(|_| Message::Heartbeat)?,
            MsgType::Vent => want(0).map(|_| Message::Vent)?,
            MsgType::Start => want(2).map(|_| Message::Start { rate_hz: u16_at(0) })?,
            MsgType::SetDuty => {
                if p.is_empty() || p.len() % 2 != 0 || p.len() > 2 * MAX_CHANNELS {
                    return Err(bad_len());
                }
                let n = p.len() / 2;
                let mut duty = [0u16; MAX_CHANNELS];
                for (c, d) in duty.iter_mut().enumerate().take(n) {
                    *d = u16_at(2 * c);
                }
                Message::SetDuty(Duties {
                    n_channels: n as u8,
                    duty,
                })
            }
            MsgType::Info => {
                want(INFO_LEN)?;
                Message::Info(Info {
                    fw_version: [p[0], p[1], p[2]],
                    protocol_version: p[3],
                    adc_bits: p[4],
                    pwm_bits: p[5],
                    n_channels: p[6],
                    // p[7] reserved: ignored on receipt so it can gain a meaning later.
                    adc_vref_mv: u16_at(8),
                    supply_divider_milli: u16_at(10),
                    pwm_high_mv: u16_at(12),
                    max_rate_hz: u16_at(14),
                    watchdog_ms: u16_at(16),
                    overpressure_counts: u16_at(18),
                    serial: u32::from_le_bytes([p[20], p[21], p[22], p[23]]),
                })
            }
            MsgType::Sample => {
                if p.len() < 4 || (p.len() - 4) % 8 != 0 || p.len() > MAX_PAYLOAD {
                    return Err(bad_len());
                }
                let n = (p.len() - 4) / 8;
                if n == 0 || usize::from(p[0]) != n {
                    return Err(FrameError::InvalidField {
                        msg_type,
                        field: "n_channels",
                        value: p[0].into(),
                    });
                }
                let mut s = RawSample {
                    n_channels: p[0],
                    flags: p[1],
                    supply: u16_at(2),
                    ..RawSample::default()
                };
                for (k, arr) in [&mut s.pressure, &mut s.flex, &mut s.monitor, &mut s.duty]
                    .into_iter()
                    .enumerate()
                {
                    let base = 4 + 2 * n * k;
                    for (c, v) in arr.iter_mut().enumerate().take(n) {
                        *v = u16_at(base + 2 * c);
                    }
                }
                Message::Sample(s)
            }
            MsgType::Ack => want(3).map(|_| Message::Ack {
                seq: u16_at(0),
                msg_type: p[2],
            })?,
            MsgType::Nack => {
                want(4)?;
                Message::Nack {
                    seq: u16_at(0),
                    msg_type: p[2],
                    code: NackCode::try_from(p[3])?,
                }
            }
            MsgType::Fault => {
                want(4)?;
                Message::Fault {
                    code: FaultCode::try_from(p[0])?,
                    channel: p[1],
                    detail: u16_at(2),
                }
            }
        })
    }
}

/// The header fields of a raw frame whose CRC checked out, even if its
/// version, type or payload was rejected: a device needs `seq` and the type
/// byte to answer NACK.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Header {
    pub version: u8,
    pub msg_type: u8,
    pub seq: u16,
    pub t_us: u32,
}

impl Header {
    /// Reads the header of a CRC-valid raw frame; `None` when `raw` is too short/long or the CRC fails.
    pub fn parse_checked(raw: &[u8]) -> Option<Header> {
        check_len_and_crc(raw).ok()?;
        Some(Header::read(raw))
    }

    fn read(raw: &[u8]) -> Header {
        Header {
            version: raw[0],
            msg_type: raw[1],
            seq: u16::from_le_bytes([raw[2], raw[3]]),
            t_us: u32::from_le_bytes([raw[4], raw[5], raw[6], raw[7]]),
        }
    }
}

fn check_len_and_crc(raw: &[u8]) -> Result<(), FrameError> {
    if raw.len() < MIN_RAW {
        return Err(FrameError::TooShort { len: raw.len() });
    }
    if raw.len() > MAX_RAW {
        return Err(FrameError::TooLong { len: raw.len() });
    }
    let body = raw.len() - CRC_LEN;
    let expected = crc16(&raw[..body]);
    let found = u16::from_le_bytes([raw[body], raw[body + 1]]);
    if expected != found {
        return Err(FrameError::Crc { expected, found });
    }
    Ok(())
}

/// One frame: sender sequence number, sender timestamp (µs) and message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Frame {
    pub seq: u16,
    pub t_us: u32,
    pub msg: Message,
}

impl Frame {
    pub fn new(seq: u16, t_us: u32, msg: Message) -> Frame {
        Frame { seq, t_us, msg }
    }

    /// Writes header + payload + CRC (the frame before COBS) and returns its length.
    pub fn to_raw(&self, buf: &mut [u8; MAX_RAW]) -> usize {
        buf[0] = VERSION;
        buf[1] = self.msg.msg_type() as u8;
        buf[2..4].copy_from_slice(&self.seq.to_le_bytes());
        buf[4..8].copy_from_slice(&self.t_us.to_le_bytes());
        let n = HEADER_LEN
            + self
                .msg
                .write_payload(&mut buf[HEADER_LEN..HEADER_LEN + MAX_PAYLOAD]);
        let crc = crc16(&buf[..n]);
        buf[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
        n + CRC_LEN
    }

    /// Appends the wire form, COBS(raw) followed by the `0x00` delimiter, to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut wire = [0u8; MAX_WIRE];
        let n = self.encode_into(&mut wire);
        out.extend_from_slice(&wire[..n]);
    }

    /// Writes the wire form (COBS + delimiter) into `wire` and returns its length (≤ 64).
    pub fn encode_into(&self, wire: &mut [u8; MAX_WIRE]) -> usize {
        let mut raw = [0u8; MAX_RAW];
        let n = self.to_raw(&mut raw);
        corncobs::encode_buf(&raw[..n], &mut wire[..])
    }

    /// The wire form as a new vector.
    pub fn to_wire(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(MAX_WIRE);
        self.encode(&mut v);
        v
    }

    /// Parses a raw frame (after COBS decoding, without delimiter). Checks, in this
    /// order: length, CRC, version, type, payload length and fields.
    pub fn from_raw(raw: &[u8]) -> Result<Frame, FrameError> {
        check_len_and_crc(raw)?;
        let h = Header::read(raw);
        if h.version != VERSION {
            return Err(FrameError::Version(h.version));
        }
        let msg_type = MsgType::try_from(h.msg_type)?;
        let msg = Message::parse_payload(msg_type, &raw[HEADER_LEN..raw.len() - CRC_LEN])?;
        Ok(Frame {
            seq: h.seq,
            t_us: h.t_us,
            msg,
        })
    }

    /// Parses one COBS-encoded frame, with or without its trailing `0x00`.
    /// For a byte stream use [`crate::codec::StreamDecoder`].
    pub fn from_wire(wire: &[u8]) -> Result<Frame, FrameError> {
        let body = wire.strip_suffix(&[DELIMITER]).unwrap_or(wire);
        let mut raw = [0u8; MAX_WIRE];
        let n = cobs_decode(body, &mut raw)?;
        Frame::from_raw(&raw[..n])
    }
}

/// Encodes a frame from raw parts without interpreting the payload, appending
/// COBS + delimiter to `out`. For tests and emulators that must produce frames a
/// receiver rejects (wrong version, unknown type, bad length); normal code uses
/// [`Frame::encode`]. Fails only when the payload exceeds [`MAX_PAYLOAD`].
pub fn encode_raw_parts(
    version: u8,
    msg_type: u8,
    seq: u16,
    t_us: u32,
    payload: &[u8],
    out: &mut Vec<u8>,
) -> Result<(), FrameError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(FrameError::TooLong {
            len: MIN_RAW + payload.len(),
        });
    }
    let mut raw = [0u8; MAX_RAW];
    raw[0] = version;
    raw[1] = msg_type;
    raw[2..4].copy_from_slice(&seq.to_le_bytes());
    raw[4..8].copy_from_slice(&t_us.to_le_bytes());
    let n = HEADER_LEN + payload.len();
    raw[HEADER_LEN..n].copy_from_slice(payload);
    let crc = crc16(&raw[..n]);
    raw[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let mut wire = [0u8; MAX_WIRE];
    let len = corncobs::encode_buf(&raw[..n + CRC_LEN], &mut wire[..]);
    out.extend_from_slice(&wire[..len]);
    Ok(())
}

/// COBS-decodes `encoded` (no `0x00` inside, no delimiter) into `out`, returning
/// the decoded length. Rejects input longer than [`MAX_ENCODED`].
pub(crate) fn cobs_decode(encoded: &[u8], out: &mut [u8; MAX_WIRE]) -> Result<usize, FrameError> {
    if encoded.len() > MAX_ENCODED {
        return Err(FrameError::TooLong { len: encoded.len() });
    }
    if encoded.contains(&DELIMITER) {
        return Err(FrameError::Cobs);
    }
    let mut term = [0u8; MAX_WIRE];
    term[..encoded.len()].copy_from_slice(encoded);
    cobs_decode_terminated(&term[..=encoded.len()], out)
}

/// COBS-decodes `terminated`: at most [`MAX_ENCODED`] non-zero bytes followed by
/// exactly one `0x00` (the stream decoder's zero-copy path). The decoded length
/// never exceeds the encoded one, so `out` cannot overflow.
pub(crate) fn cobs_decode_terminated(
    terminated: &[u8],
    out: &mut [u8; MAX_WIRE],
) -> Result<usize, FrameError> {
    debug_assert!(terminated.len() <= MAX_WIRE && terminated.last() == Some(&DELIMITER));
    corncobs::decode_buf(terminated, &mut out[..]).map_err(|_| FrameError::Cobs)
}

/// Little-endian writer over a fixed buffer (payloads are bounded by MAX_PAYLOAD).
struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl Writer<'_> {
    fn u8(&mut self, v: u8) {
        self.buf[self.pos] = v;
        self.pos += 1;
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.buf[self.pos..self.pos + b.len()].copy_from_slice(b);
        self.pos += b.len();
    }
}

/// Why one received frame (the bytes between two `0x00` delimiters) was rejected.
/// See docs/protocol.md, "Receiver rules", for the order in which they are checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// The COBS encoding is invalid (a code byte points past the end of the frame).
    #[error("invalid COBS encoding")]
    Cobs,
    /// The decoded frame is shorter than header + CRC (10 bytes).
    #[error("frame too short: {len} bytes (minimum 10)")]
    TooShort { len: usize },
    /// The frame (encoded or decoded) exceeds what fits in one 64-byte USB packet.
    #[error("frame too long: {len} bytes (maximum 62 decoded, 63 encoded)")]
    TooLong { len: usize },
    /// The CRC-16/IBM-3740 over header and payload does not match the trailer.
    #[error("CRC mismatch: computed {expected:#06x}, frame carries {found:#06x}")]
    Crc { expected: u16, found: u16 },
    /// The version byte is not [`crate::protocol::VERSION`].
    #[error("unsupported protocol version {0} (this build speaks 1)")]
    Version(u8),
    /// The type byte names no v1 message.
    #[error("unknown message type {0:#04x}")]
    UnknownType(u8),
    /// The payload length does not fit the message type.
    #[error("payload of {len} bytes is invalid for {msg_type:?}")]
    PayloadLength { msg_type: MsgType, len: usize },
    /// A payload field holds a value the protocol does not define
    /// (e.g. a channel count of 0 or above 6, an unknown NACK or FAULT code).
    #[error("{msg_type:?}.{field} = {value} is invalid")]
    InvalidField {
        msg_type: MsgType,
        field: &'static str,
        value: u32,
    },
}

impl FrameError {
    /// The NACK code a device answers this error with, when the frame's header
    /// could be trusted (CRC valid); `None` for framing/CRC errors, which are
    /// dropped silently because the sender's seq is unknown.
    pub fn nack_code(&self) -> Option<NackCode> {
        match self {
            FrameError::Version(_) => Some(NackCode::BadVersion),
            FrameError::UnknownType(_) => Some(NackCode::UnknownType),
            FrameError::PayloadLength { .. } => Some(NackCode::BadLength),
            FrameError::InvalidField { .. } => Some(NackCode::BadArgument),
            FrameError::Cobs
            | FrameError::TooShort { .. }
            | FrameError::TooLong { .. }
            | FrameError::Crc { .. } => None,
        }
    }

    /// True for a CRC mismatch (counted as `crc_errors`); every other error is `malformed`.
    pub fn is_crc(&self) -> bool {
        matches!(self, FrameError::Crc { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn longest_frame_fits_one_usb_packet() {
        let s = RawSample {
            n_channels: 6,
            flags: 0xFF,
            supply: 0xFFFF,
            pressure: [0xFFFF; 6],
            flex: [0xFFFF; 6],
            monitor: [0xFFFF; 6],
            duty: [0xFFFF; 6],
        };
        let wire = Frame::new(0xFFFF, u32::MAX, Message::Sample(s)).to_wire();
        assert_eq!(wire.len(), MAX_WIRE);
        assert!(wire.len() <= 64);
    }
}
