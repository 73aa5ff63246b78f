//! Bindings for the rig's external instruments: the ATI RDT and Net F/T CAN
//! decoders, the NatNet decoder, and `PeripheralSim`, the emulated load cell
//! and mocap servers (their own Rust threads) for Python clients and tests.
//! The codecs live in `psg_io::sources`, the servers in `firmware_sim::serve`.
use std::sync::{Arc, Mutex};

use firmware_sim::plant::{RigSnapshot, SharedSnapshot};
use firmware_sim::serve::natnet::{NatNetServer, NatNetServerConfig};
use firmware_sim::serve::netft_can::{NetFtCanConfig, NetFtCanServer};
use firmware_sim::serve::packet_loss::PacketLossConfig;
use firmware_sim::serve::rdt::{RdtServer, RdtServerConfig};
use psg_io::loadcell::status_flags;
use psg_io::source::flags;
use psg_io::sources::natnet::{
    self as nn, msg, split_message, DataDescription, ModelDef, ServerInfo, Version,
};
use psg_io::sources::natnet_frame::FrameOfData;
use psg_io::sources::netft_can::{NetFtAssembler, NetFtSample, NetFtScale, STATUS_RANGE_EXCEEDED};
use psg_io::sources::rdt::{decode_records, RdtCommand, RdtRequest, RdtScale};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::errors::{config_error, protocol_error};

fn positive(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(config_error(format!(
            "{name} = {v} must be a positive number"
        )))
    }
}

/// The 8-byte RDT request: `command` is "stop", "realtime", "buffered", "bias" or "reset_latch".
#[pyfunction]
#[pyo3(signature = (command, sample_count = 0))]
fn rdt_request<'py>(
    py: Python<'py>,
    command: &str,
    sample_count: u32,
) -> PyResult<Bound<'py, PyBytes>> {
    let command = match command {
        "stop" => RdtCommand::Stop,
        "realtime" => RdtCommand::RealTime,
        "buffered" => RdtCommand::Buffered,
        "bias" => RdtCommand::Bias,
        "reset_latch" => RdtCommand::ResetThresholdLatch,
        other => {
            return Err(protocol_error(format!(
                "unknown RDT command {other:?} (stop, realtime, buffered, bias, reset_latch)"
            )))
        }
    };
    Ok(PyBytes::new(
        py,
        &RdtRequest {
            command,
            sample_count,
        }
        .encode(),
    ))
}

/// Decode an RDT datagram (1 or more 36-byte records) into dicts with
/// `rdt_sequence`, `ft_sequence`, `status`, `overload`, `counts` and `wrench`
/// (Fx, Fy, Fz in N, Tx, Ty, Tz in N·m). Raises ProtocolError if it is not whole records.
#[pyfunction]
#[pyo3(signature = (packet, *, counts_per_force = 1e6, counts_per_torque = 1e6))]
fn rdt_decode<'py>(
    py: Python<'py>,
    packet: &[u8],
    counts_per_force: f64,
    counts_per_torque: f64,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let scale = RdtScale {
        counts_per_force: positive("counts_per_force", counts_per_force)?,
        counts_per_torque: positive("counts_per_torque", counts_per_torque)?,
    };
    let records = decode_records(packet).map_err(|e| protocol_error(e.to_string()))?;
    records
        .iter()
        .map(|r| {
            let d = PyDict::new(py);
            d.set_item("rdt_sequence", r.rdt_sequence)?;
            d.set_item("ft_sequence", r.ft_sequence)?;
            d.set_item("status", r.status)?;
            d.set_item("overload", r.overloaded())?;
            d.set_item("counts", r.counts.to_vec())?;
            d.set_item("wrench", scale.to_wrench(&r.counts).to_vec())?;
            Ok(d)
        })
        .collect()
}

/// Pairs Net F/T CAN answer frames (base+5, base+6) into samples; counts bad frames and gaps.
#[pyclass(name = "NetFtCanDecoder", module = "psg._psg_io")]
struct PyNetFtCanDecoder {
    inner: NetFtAssembler,
    scale: NetFtScale,
}

fn sample_to_dict<'py>(
    py: Python<'py>,
    s: &NetFtSample,
    scale: &NetFtScale,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("counts", s.counts.to_vec())?;
    d.set_item("wrench", scale.to_wrench(&s.counts).to_vec())?;
    d.set_item("status", s.status)?;
    // The load cell's one status rule (psg_io::loadcell), as for RDT.
    let bits = status_flags(u32::from(s.status), u32::from(STATUS_RANGE_EXCEEDED));
    d.set_item("overload", bits & flags::SATURATED != 0)?;
    d.set_item("status_error", bits & flags::FAULT != 0)?;
    d.set_item("sample", s.sample)?;
    Ok(d)
}

#[pymethods]
impl PyNetFtCanDecoder {
    #[new]
    #[pyo3(signature = (base_id, *, counts_per_force = 32.0, counts_per_torque = 1000.0))]
    fn new(base_id: u32, counts_per_force: f64, counts_per_torque: f64) -> PyResult<Self> {
        if base_id + 6 > 0x7FF {
            return Err(config_error(format!(
                "base_id {base_id:#x}: base+6 must be an 11-bit id"
            )));
        }
        let scale = NetFtScale {
            counts_per_force: positive("counts_per_force", counts_per_force)?,
            counts_per_torque: positive("counts_per_torque", counts_per_torque)?,
        };
        Ok(PyNetFtCanDecoder {
            inner: NetFtAssembler::new(base_id),
            scale,
        })
    }

    /// The box's base CAN ID.
    #[getter]
    fn base_id(&self) -> u32 {
        self.inner.base_id()
    }

    /// `(arbitration_id, data)` of the short-sample request.
    fn request<'py>(&self, py: Python<'py>) -> (u32, Bound<'py, PyBytes>) {
        let (id, data) = self.inner.request();
        (id, PyBytes::new(py, &data))
    }

    /// `(arbitration_id, data)` of the bias request.
    fn bias_request<'py>(&self, py: Python<'py>) -> (u32, Bound<'py, PyBytes>) {
        let (id, data) = self.inner.bias_request();
        (id, PyBytes::new(py, &data))
    }

    /// Feed one received frame: a dict (`counts`, `wrench`, `status`, `overload`,
    /// `sample`) when it completes a sample, else None. A bad answer frame
    /// raises ProtocolError after being counted in `malformed`.
    fn feed<'py>(
        &mut self,
        py: Python<'py>,
        arbitration_id: u32,
        data: &[u8],
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        match self.inner.feed(arbitration_id, data) {
            Ok(Some(s)) => Ok(Some(sample_to_dict(py, &s, &self.scale)?)),
            Ok(None) => Ok(None),
            Err(e) => Err(protocol_error(e.to_string())),
        }
    }

    /// Answer frames rejected so far.
    #[getter]
    fn malformed(&self) -> u64 {
        self.inner.malformed
    }

    /// Samples skipped according to the box's sample counter.
    #[getter]
    fn gaps(&self) -> u64 {
        self.inner.gaps
    }

    /// Samples whose sample# had already arrived (not returned).
    #[getter]
    fn duplicates(&self) -> u64 {
        self.inner.duplicates
    }

    /// Samples that arrived after a higher sample# (not returned).
    #[getter]
    fn reordered(&self) -> u64 {
        self.inner.reordered
    }
}

/// A NatNet CONNECT datagram asking for protocol `major.minor`.
#[pyfunction]
#[pyo3(signature = (major = 4, minor = 1))]
fn natnet_connect(py: Python<'_>, major: u8, minor: u8) -> Bound<'_, PyBytes> {
    PyBytes::new(py, &nn::encode_connect(Version::new(major, minor)))
}

/// A header-only NatNet request (KEEPALIVE = 10, REQUEST_MODELDEF = 4, DISCONNECT = 9, ...).
#[pyfunction]
fn natnet_request(py: Python<'_>, message_id: u16) -> Bound<'_, PyBytes> {
    PyBytes::new(py, &nn::encode_request(message_id))
}

fn server_info_dict<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyDict>,
    info: &ServerInfo,
) -> PyResult<()> {
    d.set_item("app_name", &info.app_name)?;
    d.set_item("server_version", info.server_version.0.map(u32::from))?;
    d.set_item("natnet_version", info.natnet_version.0.map(u32::from))?;
    d.set_item("high_res_clock_hz", info.high_res_clock_hz)?;
    d.set_item("multicast", info.multicast)?;
    let _ = py;
    Ok(())
}

fn model_def_dict<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, def: &ModelDef) -> PyResult<()> {
    let sets = PyDict::new(py);
    let mut rigid_bodies = Vec::new();
    for desc in &def.descriptions {
        match desc {
            DataDescription::MarkerSet { name, marker_names } => {
                sets.set_item(name, marker_names.clone())?
            }
            DataDescription::RigidBody { name, id, .. } => rigid_bodies.push((name.clone(), *id)),
            DataDescription::Other { .. } => {}
        }
    }
    d.set_item("marker_sets", sets)?;
    d.set_item("rigid_bodies", rigid_bodies)?;
    Ok(())
}

/// A labelled marker for Python: model id, marker id, position in mm, occluded.
type LabeledMm = (u16, u16, (f64, f64, f64), bool);

fn frame_dict<'py>(py: Python<'py>, d: &Bound<'py, PyDict>, f: &FrameOfData) -> PyResult<()> {
    let mm = |p: &[f32; 3]| {
        (
            f64::from(p[0]) * 1000.0,
            f64::from(p[1]) * 1000.0,
            f64::from(p[2]) * 1000.0,
        )
    };
    d.set_item("frame_number", f.frame_number)?;
    d.set_item("timestamp", f.suffix.timestamp)?;
    d.set_item(
        "stamp_camera_mid_exposure",
        f.suffix.stamp_camera_mid_exposure,
    )?;
    let sets = PyDict::new(py);
    for s in &f.marker_sets {
        sets.set_item(&s.name, s.positions.iter().map(mm).collect::<Vec<_>>())?;
    }
    d.set_item("marker_sets_mm", sets)?;
    let labeled: Vec<LabeledMm> = f
        .labeled_markers
        .iter()
        .map(|m| (m.model_id(), m.marker_id(), mm(&m.position), m.occluded()))
        .collect();
    d.set_item("labeled_markers_mm", labeled)?;
    d.set_item(
        "rigid_bodies",
        f.rigid_bodies
            .iter()
            .map(|r| (r.id, mm(&r.position), r.params & 1 != 0))
            .collect::<Vec<_>>(),
    )?;
    Ok(())
}

/// Decode one NatNet datagram from a server: a dict with `message_id` and, for
/// SERVERINFO / MODELDEF / FRAMEOFDATA, their fields (positions in mm;
/// labelled markers as `(model_id, marker_id, (x, y, z), occluded)`).
/// Raises ProtocolError on a malformed or truncated packet.
#[pyfunction]
// text_signature: PyO3 renders a tuple default as `...`.
#[pyo3(
    signature = (packet, *, version = (4, 1)),
    text_signature = "(packet, *, version=(4, 1))"
)]
fn natnet_decode<'py>(
    py: Python<'py>,
    packet: &[u8],
    version: (u8, u8),
) -> PyResult<Bound<'py, PyDict>> {
    let version = Version::new(version.0, version.1);
    let err = |e: nn::NatNetError| protocol_error(e.to_string());
    let (id, payload) = split_message(packet).map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("message_id", id)?;
    match id {
        msg::SERVERINFO => {
            server_info_dict(py, &d, &ServerInfo::decode_payload(payload).map_err(err)?)?
        }
        msg::MODELDEF => model_def_dict(
            py,
            &d,
            &ModelDef::decode_payload(payload, version).map_err(err)?,
        )?,
        msg::FRAMEOFDATA => frame_dict(
            py,
            &d,
            &FrameOfData::decode_payload(payload, version).map_err(err)?,
        )?,
        _ => d.set_item("payload", PyBytes::new(py, payload))?,
    }
    Ok(d)
}

/// The emulated load cell (RDT/UDP and Net F/T CAN over socketcand/TCP) and
/// mocap (NatNet/UDP) on 127.0.0.1, streaming from their own threads the rig
/// state set with `set_state`. For trying clients without the full emulator.
#[pyclass(name = "PeripheralSim", module = "psg._psg_io")]
struct PyPeripheralSim {
    snapshot: SharedSnapshot,
    rdt: Option<RdtServer>,
    can: Option<NetFtCanServer>,
    natnet: Option<NatNetServer>,
}

fn running<T>(s: &Option<T>) -> PyResult<&T> {
    s.as_ref()
        .ok_or_else(|| config_error("PeripheralSim is stopped"))
}

#[pymethods]
impl PyPeripheralSim {
    #[new]
    #[pyo3(signature = (*, rdt_port = 0, socketcand_port = 0, natnet_port = 0, can_base_id = 0x100, rdt_rate_hz = 200.0, natnet_rate_hz = 120.0, counts_per_force = 1e6, counts_per_torque = 1e6, loss_rate = 0.0, seed = 0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        rdt_port: u16,
        socketcand_port: u16,
        natnet_port: u16,
        can_base_id: u32,
        rdt_rate_hz: f64,
        natnet_rate_hz: f64,
        counts_per_force: f64,
        counts_per_torque: f64,
        loss_rate: f64,
        seed: u64,
    ) -> PyResult<Self> {
        let snapshot: SharedSnapshot = Arc::new(Mutex::new(RigSnapshot {
            markers_mm: vec![[0.0; 3]; 30],
            marker_visible: vec![true; 30],
            ..RigSnapshot::default()
        }));
        let loss = PacketLossConfig {
            rate: loss_rate,
            seed,
        };
        let rdt_cfg = RdtServerConfig {
            port: rdt_port,
            rate_hz: rdt_rate_hz,
            counts_per_force,
            counts_per_torque,
            loss,
            ..RdtServerConfig::default()
        };
        let can_cfg = NetFtCanConfig {
            port: socketcand_port,
            base_id: can_base_id,
            ..NetFtCanConfig::default()
        };
        // The mocap's drops draw from their own stream, so the two faults stay independent.
        let natnet_cfg = NatNetServerConfig {
            port: natnet_port,
            rate_hz: natnet_rate_hz,
            loss: PacketLossConfig {
                rate: loss_rate,
                seed: seed ^ 0x9E37_79B9,
            },
            ..NatNetServerConfig::default()
        };
        let s = snapshot.clone();
        let started = py.detach(move || -> std::io::Result<_> {
            Ok((
                RdtServer::start(rdt_cfg, s.clone())?,
                NetFtCanServer::start(can_cfg, s.clone())?,
                NatNetServer::start(natnet_cfg, s)?,
            ))
        });
        let (rdt, can, natnet) = started
            .map_err(|e| config_error(format!("cannot start the peripheral servers: {e}")))?;
        Ok(PyPeripheralSim {
            snapshot,
            rdt: Some(rdt),
            can: Some(can),
            natnet: Some(natnet),
        })
    }

    /// Set what the instruments measure from now on. `markers_mm` is (30, 3)-like, `marker_visible` 30 bools.
    // text_signature: PyO3 renders a tuple default as `...`.
    #[pyo3(
        signature = (*, t_s, force_n = (0.0, 0.0, 0.0), torque_nm = (0.0, 0.0, 0.0), overload = false, markers_mm = None, marker_visible = None),
        text_signature = "($self, *, t_s, force_n=(0.0, 0.0, 0.0), torque_nm=(0.0, 0.0, 0.0), overload=False, markers_mm=None, marker_visible=None)"
    )]
    fn set_state(
        &self,
        t_s: f64,
        force_n: (f64, f64, f64),
        torque_nm: (f64, f64, f64),
        overload: bool,
        markers_mm: Option<Vec<(f64, f64, f64)>>,
        marker_visible: Option<Vec<bool>>,
    ) -> PyResult<()> {
        let mut s = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = &markers_mm {
            if m.len() != s.markers_mm.len() {
                return Err(config_error(format!(
                    "markers_mm has {} markers, the rig has {}",
                    m.len(),
                    s.markers_mm.len()
                )));
            }
        }
        if let Some(v) = &marker_visible {
            if v.len() != s.marker_visible.len() {
                return Err(config_error(format!(
                    "marker_visible has {} entries, the rig has {}",
                    v.len(),
                    s.marker_visible.len()
                )));
            }
        }
        s.t_s = t_s;
        s.force_n = [force_n.0, force_n.1, force_n.2];
        s.torque_nm = [torque_nm.0, torque_nm.1, torque_nm.2];
        s.overload = overload;
        if let Some(m) = markers_mm {
            s.markers_mm = m.into_iter().map(|p| [p.0, p.1, p.2]).collect();
        }
        if let Some(v) = marker_visible {
            s.marker_visible = v;
        }
        Ok(())
    }

    /// `{"rdt": "127.0.0.1:P", "socketcand": ..., "can_base_id": ID, "natnet": ...}`.
    #[getter]
    fn endpoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("rdt", running(&self.rdt)?.addr().to_string())?;
        d.set_item("socketcand", running(&self.can)?.addr().to_string())?;
        d.set_item("can_base_id", running(&self.can)?.base_id())?;
        d.set_item("natnet", running(&self.natnet)?.addr().to_string())?;
        Ok(d)
    }

    /// Server-side counters of the three servers.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (r, c, n) = (
            running(&self.rdt)?.stats(),
            running(&self.can)?.stats(),
            running(&self.natnet)?.stats(),
        );
        let d = PyDict::new(py);
        d.set_item("rdt_records", r.records)?;
        d.set_item("rdt_datagrams_dropped", r.datagrams_dropped)?;
        d.set_item("rdt_bad_requests", r.bad_requests)?;
        d.set_item("can_samples", c.samples)?;
        d.set_item("can_biases", c.biases)?;
        d.set_item("can_bad_messages", c.bad_messages)?;
        d.set_item("natnet_frames", n.frames)?;
        d.set_item("natnet_frames_dropped", n.frames_dropped)?;
        d.set_item("natnet_connects", n.connects)?;
        Ok(d)
    }

    /// Stop the servers and join their threads (idempotent).
    fn stop(&mut self, py: Python<'_>) {
        let (rdt, can, natnet) = (self.rdt.take(), self.can.take(), self.natnet.take());
        py.detach(move || {
            // Dropping a server stops it and joins its threads.
            drop((rdt, can, natnet));
        });
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, py: Python<'_>, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.stop(py);
        false
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rdt_request, m)?)?;
    m.add_function(wrap_pyfunction!(rdt_decode, m)?)?;
    m.add_function(wrap_pyfunction!(natnet_connect, m)?)?;
    m.add_function(wrap_pyfunction!(natnet_request, m)?)?;
    m.add_function(wrap_pyfunction!(natnet_decode, m)?)?;
    m.add_class::<PyNetFtCanDecoder>()?;
    m.add_class::<PyPeripheralSim>()?;
    Ok(())
}
