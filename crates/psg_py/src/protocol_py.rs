//! Protocol v1 bindings: frame encoding, a chunk-fed `StreamDecoder` and its
//! numpy fast path. Frames cross into Python as plain dicts (`"type"` is the
//! protocol name, e.g. `"SET_DUTY"`); the logic lives in `psg_io::protocol/codec`.
use numpy::{IntoPyArray, PyArrayMethods};
use psg_io::codec::{DecoderStats, StreamDecoder};
use psg_io::protocol::{
    encode_raw_parts, Duties, FaultCode, Frame, Info, Message, MsgType, NackCode, RawSample,
    MAX_CHANNELS, VERSION,
};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::errors::{frame_error, protocol_error};

fn msg_type_from_name(name: &str) -> PyResult<MsgType> {
    MsgType::ALL
        .into_iter()
        .find(|t| t.name() == name)
        .ok_or_else(|| protocol_error(format!("unknown message type {name:?}")))
}

/// A required dict item, converted; a missing/ill-typed one names the key.
fn item<'py, T: for<'a> FromPyObject<'a, 'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    let v = d
        .get_item(key)?
        .ok_or_else(|| protocol_error(format!("missing field {key:?}")))?;
    v.extract::<T>()
        .map_err(|e| protocol_error(format!("field {key:?}: {}", Into::<PyErr>::into(e))))
}

fn counts(v: &[u16], what: &str, msg_type: MsgType) -> PyResult<[u16; MAX_CHANNELS]> {
    if v.is_empty() || v.len() > MAX_CHANNELS {
        return Err(protocol_error(format!(
            "{}.{what} needs 1 to {MAX_CHANNELS} values, got {}",
            msg_type.name(),
            v.len()
        )));
    }
    let mut a = [0u16; MAX_CHANNELS];
    a[..v.len()].copy_from_slice(v);
    Ok(a)
}

/// INFO as a dict (also used by the sensor and device bindings).
pub fn info_to_dict<'py>(py: Python<'py>, i: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "fw_version",
        (i.fw_version[0], i.fw_version[1], i.fw_version[2]),
    )?;
    d.set_item("protocol_version", i.protocol_version)?;
    d.set_item("adc_bits", i.adc_bits)?;
    d.set_item("pwm_bits", i.pwm_bits)?;
    d.set_item("n_channels", i.n_channels)?;
    d.set_item("adc_vref_mv", i.adc_vref_mv)?;
    d.set_item("supply_divider_milli", i.supply_divider_milli)?;
    d.set_item("pwm_high_mv", i.pwm_high_mv)?;
    d.set_item("max_rate_hz", i.max_rate_hz)?;
    d.set_item("watchdog_ms", i.watchdog_ms)?;
    d.set_item("overpressure_counts", i.overpressure_counts)?;
    d.set_item("serial", i.serial)?;
    Ok(d)
}

/// INFO from a dict with the keys of [`info_to_dict`] (extra keys are ignored).
pub fn info_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Info> {
    let fw: (u8, u8, u8) = item(d, "fw_version")?;
    Ok(Info {
        fw_version: [fw.0, fw.1, fw.2],
        protocol_version: item(d, "protocol_version")?,
        adc_bits: item(d, "adc_bits")?,
        pwm_bits: item(d, "pwm_bits")?,
        n_channels: item(d, "n_channels")?,
        adc_vref_mv: item(d, "adc_vref_mv")?,
        supply_divider_milli: item(d, "supply_divider_milli")?,
        pwm_high_mv: item(d, "pwm_high_mv")?,
        max_rate_hz: item(d, "max_rate_hz")?,
        watchdog_ms: item(d, "watchdog_ms")?,
        overpressure_counts: item(d, "overpressure_counts")?,
        serial: item(d, "serial")?,
    })
}

/// A frame as a dict: `type`, `seq`, `t_us` and the message's fields.
pub fn frame_to_dict<'py>(py: Python<'py>, f: &Frame) -> PyResult<Bound<'py, PyDict>> {
    let d = match &f.msg {
        Message::Info(i) => info_to_dict(py, i)?,
        _ => PyDict::new(py),
    };
    d.set_item("type", f.msg.msg_type().name())?;
    d.set_item("seq", f.seq)?;
    d.set_item("t_us", f.t_us)?;
    match &f.msg {
        Message::GetInfo
        | Message::Stop
        | Message::Heartbeat
        | Message::Vent
        | Message::Info(_) => {}
        Message::Start { rate_hz } => d.set_item("rate_hz", rate_hz)?,
        Message::SetDuty(duties) => d.set_item("duty", duties.as_slice().to_vec())?,
        Message::Sample(s) => {
            let n = s.channels();
            d.set_item("n_channels", s.n_channels)?;
            d.set_item("flags", s.flags)?;
            d.set_item("supply", s.supply)?;
            d.set_item("pressure", s.pressure[..n].to_vec())?;
            d.set_item("flex", s.flex[..n].to_vec())?;
            d.set_item("monitor", s.monitor[..n].to_vec())?;
            d.set_item("duty", s.duty[..n].to_vec())?;
        }
        Message::Ack { seq, msg_type } => {
            d.set_item("acked_seq", seq)?;
            d.set_item("acked_type", msg_type)?;
        }
        Message::Nack {
            seq,
            msg_type,
            code,
        } => {
            d.set_item("nacked_seq", seq)?;
            d.set_item("nacked_type", msg_type)?;
            d.set_item("error", *code as u8)?;
            d.set_item("error_name", format!("{code:?}"))?;
        }
        Message::Fault {
            code,
            channel,
            detail,
        } => {
            d.set_item("code", *code as u8)?;
            d.set_item("code_name", format!("{code:?}"))?;
            d.set_item("channel", channel)?;
            d.set_item("detail", detail)?;
        }
    }
    Ok(d)
}

/// The inverse of [`frame_to_dict`].
pub fn frame_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Frame> {
    let type_name: String = item(d, "type")?;
    let msg_type = msg_type_from_name(&type_name)?;
    let msg = match msg_type {
        MsgType::GetInfo => Message::GetInfo,
        MsgType::Stop => Message::Stop,
        MsgType::Heartbeat => Message::Heartbeat,
        MsgType::Vent => Message::Vent,
        MsgType::Start => Message::Start {
            rate_hz: item(d, "rate_hz")?,
        },
        MsgType::SetDuty => Message::SetDuty(
            Duties::new(&item::<Vec<u16>>(d, "duty")?).map_err(|e| frame_error(&e))?,
        ),
        MsgType::Info => Message::Info(info_from_dict(d)?),
        MsgType::Sample => {
            let pressure: Vec<u16> = item(d, "pressure")?;
            let n = pressure.len();
            let arr = |key: &str| -> PyResult<[u16; MAX_CHANNELS]> {
                let v: Vec<u16> = item(d, key)?;
                if v.len() != n {
                    return Err(protocol_error(format!(
                        "SAMPLE.{key} has {} values, pressure has {n}",
                        v.len()
                    )));
                }
                counts(&v, key, msg_type)
            };
            Message::Sample(RawSample {
                n_channels: n as u8,
                flags: item(d, "flags")?,
                supply: item(d, "supply")?,
                pressure: counts(&pressure, "pressure", msg_type)?,
                flex: arr("flex")?,
                monitor: arr("monitor")?,
                duty: arr("duty")?,
            })
        }
        MsgType::Ack => Message::Ack {
            seq: item(d, "acked_seq")?,
            msg_type: item(d, "acked_type")?,
        },
        MsgType::Nack => Message::Nack {
            seq: item(d, "nacked_seq")?,
            msg_type: item(d, "nacked_type")?,
            code: NackCode::try_from(item::<u8>(d, "error")?).map_err(|e| frame_error(&e))?,
        },
        MsgType::Fault => Message::Fault {
            code: FaultCode::try_from(item::<u8>(d, "code")?).map_err(|e| frame_error(&e))?,
            channel: item(d, "channel")?,
            detail: item(d, "detail")?,
        },
    };
    Ok(Frame {
        seq: item(d, "seq")?,
        t_us: item(d, "t_us")?,
        msg,
    })
}

pub fn stats_to_dict<'py>(py: Python<'py>, s: &DecoderStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("frames", s.frames)?;
    d.set_item("bytes", s.bytes)?;
    d.set_item("crc_errors", s.crc_errors)?;
    d.set_item("malformed", s.malformed)?;
    d.set_item("seq_gaps", s.seq_gaps)?;
    d.set_item("dropped_frames", s.dropped_frames)?;
    d.set_item("duplicates", s.duplicates)?;
    d.set_item("reordered", s.reordered)?;
    Ok(d)
}

/// Wire bytes (COBS + 0x00) of a frame built from raw parts; the payload is not
/// checked against the type, so invalid frames can be made on purpose.
#[pyfunction]
// text_signature: PyO3 renders a const default as `...`; help() and the stub show 1.
#[pyo3(
    signature = (seq, t_us, msg_type, payload, *, version = VERSION),
    text_signature = "(seq, t_us, msg_type, payload, *, version=1)"
)]
fn encode_frame<'py>(
    py: Python<'py>,
    seq: u16,
    t_us: u32,
    msg_type: u8,
    payload: &[u8],
    version: u8,
) -> PyResult<Bound<'py, PyBytes>> {
    let mut out = Vec::new();
    encode_raw_parts(version, msg_type, seq, t_us, payload, &mut out)
        .map_err(|e| frame_error(&e))?;
    Ok(PyBytes::new(py, &out))
}

/// Wire bytes of a message given as a dict (the form `StreamDecoder.feed` returns).
#[pyfunction]
fn encode_message<'py>(
    py: Python<'py>,
    frame: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyBytes>> {
    Ok(PyBytes::new(py, &frame_from_dict(frame)?.to_wire()))
}

/// Wire bytes of SET_DUTY with 16-bit duties (0 = 0 %, 65535 = 100 %).
#[pyfunction]
fn encode_set_duty<'py>(
    py: Python<'py>,
    seq: u16,
    t_us: u32,
    duty: Vec<u16>,
) -> PyResult<Bound<'py, PyBytes>> {
    let duties = Duties::new(&duty).map_err(|e| frame_error(&e))?;
    Ok(PyBytes::new(
        py,
        &Frame::new(seq, t_us, Message::SetDuty(duties)).to_wire(),
    ))
}

/// Decodes one wire frame (with or without its trailing 0x00); raises ProtocolError.
#[pyfunction]
fn decode_frame<'py>(py: Python<'py>, wire: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    let frame = Frame::from_wire(wire).map_err(|e| frame_error(&e))?;
    frame_to_dict(py, &frame)
}

/// CRC-16/IBM-3740 of `data`.
#[pyfunction]
fn crc16(data: &[u8]) -> u16 {
    psg_io::protocol::crc16(data)
}

/// Samples decoded by the fast path, one row per SAMPLE frame.
#[derive(Default)]
struct SampleColumns {
    seq: Vec<u16>,
    t_us: Vec<u32>,
    flags: Vec<u8>,
    supply: Vec<u16>,
    /// pressure, flex, monitor, duty: row-major, `width` values per row.
    counts: [Vec<u16>; 4],
    /// Channels per row: the widest sample so far (narrower rows are zero-padded).
    width: usize,
    other_frames: u64,
}

impl SampleColumns {
    /// Room for about `bytes / 40` rows (a 3-channel SAMPLE is 40 bytes on the wire).
    fn with_capacity_for(bytes: usize) -> Self {
        let rows = bytes / 40 + 1;
        let counts = std::array::from_fn(|_| Vec::with_capacity(rows * 3));
        SampleColumns {
            seq: Vec::with_capacity(rows),
            t_us: Vec::with_capacity(rows),
            flags: Vec::with_capacity(rows),
            supply: Vec::with_capacity(rows),
            counts,
            ..Default::default()
        }
    }

    fn push(&mut self, f: Frame) {
        let Message::Sample(s) = f.msg else {
            self.other_frames += 1;
            return;
        };
        let n = s.channels();
        if n > self.width {
            self.widen(n);
        }
        self.seq.push(f.seq);
        self.t_us.push(f.t_us);
        self.flags.push(s.flags);
        self.supply.push(s.supply);
        // Entries >= n_channels are 0 in a decoded RawSample, so this pads narrow rows.
        for (col, src) in self
            .counts
            .iter_mut()
            .zip([&s.pressure, &s.flex, &s.monitor, &s.duty])
        {
            col.extend_from_slice(&src[..self.width]);
        }
    }

    /// Re-lays the rows so far at a wider channel count (only when a stream changes N).
    fn widen(&mut self, width: usize) {
        let old = self.width;
        for col in &mut self.counts {
            let mut wide = Vec::with_capacity(col.capacity().max(self.seq.len() * width));
            for row in col.chunks_exact(old.max(1)).take(self.seq.len()) {
                wide.extend_from_slice(&row[..old]);
                wide.resize(wide.len() + width - old, 0);
            }
            *col = wide;
        }
        self.width = width;
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let rows = self.seq.len();
        let d = PyDict::new(py);
        d.set_item("seq", self.seq.into_pyarray(py))?;
        d.set_item("t_us", self.t_us.into_pyarray(py))?;
        d.set_item("flags", self.flags.into_pyarray(py))?;
        d.set_item("supply", self.supply.into_pyarray(py))?;
        for (name, col) in ["pressure", "flex", "monitor", "duty"]
            .into_iter()
            .zip(self.counts)
        {
            d.set_item(name, col.into_pyarray(py).reshape([rows, self.width])?)?;
        }
        d.set_item("other_frames", self.other_frames)?;
        Ok(d)
    }
}

/// Chunk-fed protocol v1 decoder. Never raises on bad bytes: they are counted in `stats`.
#[pyclass(name = "StreamDecoder", module = "psg._psg_io")]
struct PyStreamDecoder {
    inner: StreamDecoder,
}

#[pymethods]
impl PyStreamDecoder {
    #[new]
    fn new() -> Self {
        PyStreamDecoder {
            inner: StreamDecoder::new(),
        }
    }

    /// Feeds bytes; returns the frames they complete, as dicts.
    fn feed<'py>(&mut self, py: Python<'py>, data: &[u8]) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let mut frames = Vec::new();
        self.inner.feed(data, |f| frames.push(f));
        frames.iter().map(|f| frame_to_dict(py, f)).collect()
    }

    /// Fast path: feeds bytes and returns the completed SAMPLE frames as numpy
    /// arrays (`seq`, `t_us`, `flags`, `supply` of shape (n,); `pressure`, `flex`,
    /// `monitor`, `duty` of shape (n, channels)) plus `other_frames`, the count of
    /// non-SAMPLE frames skipped. Runs without the GIL.
    fn decode_samples<'py>(
        &mut self,
        py: Python<'py>,
        data: &[u8],
    ) -> PyResult<Bound<'py, PyDict>> {
        let inner = &mut self.inner;
        let cols = py.detach(|| {
            let mut cols = SampleColumns::with_capacity_for(data.len());
            inner.feed(data, |f| cols.push(f));
            cols
        });
        cols.into_dict(py)
    }

    /// Feeds bytes and returns only how many valid frames they completed (for benchmarks).
    fn count_frames(&mut self, py: Python<'_>, data: &[u8]) -> u64 {
        let inner = &mut self.inner;
        py.detach(|| {
            let mut n = 0u64;
            inner.feed(data, |_| n += 1);
            n
        })
    }

    /// Counters: frames, bytes, crc_errors, malformed, seq_gaps, dropped_frames, duplicates, reordered.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_to_dict(py, &self.inner.stats())
    }

    /// Forgets the last seq (after a reconnect), so the next frame is not a gap.
    fn reset_seq(&mut self) {
        self.inner.reset_seq();
    }

    /// Bytes held of a frame whose delimiter has not arrived.
    #[getter]
    fn pending_len(&self) -> usize {
        self.inner.pending_len()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PROTOCOL_VERSION", VERSION)?;
    m.add("MAX_CHANNELS", MAX_CHANNELS)?;
    m.add("MAX_WIRE", psg_io::protocol::MAX_WIRE)?;
    m.add_function(wrap_pyfunction!(encode_frame, m)?)?;
    m.add_function(wrap_pyfunction!(encode_message, m)?)?;
    m.add_function(wrap_pyfunction!(encode_set_duty, m)?)?;
    m.add_function(wrap_pyfunction!(decode_frame, m)?)?;
    m.add_function(wrap_pyfunction!(crc16, m)?)?;
    m.add_class::<PyStreamDecoder>()?;
    Ok(())
}
