//! The sampler binding: `psg._psg_io.Sampler`. The sampler thread lives in
//! `psg_io::sampler` and never touches Python; this file opens the parts,
//! waits for rows with the GIL released and hands the row buffers to numpy
//! without copying them.
//!
//! Virtual time: other bindings build the parts themselves (an in-memory
//! transport, a `VirtualClock`) and wrap them with [`PySampler::from_sampler`].
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use numpy::{IntoPyArray, PyArrayMethods};
use psg_io::clock::MonotonicClock;
use psg_io::external_source::ExternalSource;
use psg_io::open_source;
use psg_io::psoc::{AtmosphericReference, LinkEvent, PsocConfig, PsocLink};
use psg_io::sampler::{Batch, Sampler, SamplerConfig, SamplerHandle, SamplerStats, VentReason};
use psg_io::sensors::Calibration;
use psg_io::source::{Source, SyntheticSource};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{
    calibration_error, config_error, new_err, psoc_err, sampler_err, source_err, ErrorKind,
};
use crate::external_py::PyExternalFeed;
use crate::protocol_py::info_to_dict;

/// The device session settings every sampler binding takes: the calibration
/// file (`None` = nominal parts) and the pressure limit, both checked here.
pub fn psoc_config(calibration: Option<&Path>, max_pressure_kpa: f64) -> PyResult<PsocConfig> {
    if !(max_pressure_kpa.is_finite() && max_pressure_kpa > 0.0) {
        return Err(config_error(format!(
            "max_pressure_kpa = {max_pressure_kpa} must be a positive number of kPa"
        )));
    }
    let calibration = match calibration {
        Some(path) => Some(Calibration::from_path(path).map_err(|e| calibration_error(&e))?),
        None => None,
    };
    Ok(PsocConfig {
        calibration,
        max_pressure_kpa: Some(max_pressure_kpa),
        ..PsocConfig::default()
    })
}

/// A load cell / mocap argument: a source URL, or a feed pushed from Python.
enum SourceSpec {
    Url(String),
    Feed(ExternalSource),
}

impl SourceSpec {
    fn extract(arg: &Bound<'_, PyAny>) -> PyResult<SourceSpec> {
        if let Ok(feed) = arg.cast::<PyExternalFeed>() {
            return Ok(SourceSpec::Feed(feed.get().source()));
        }
        match arg.extract::<String>() {
            Ok(url) => Ok(SourceSpec::Url(url)),
            Err(_) => Err(config_error(format!(
                "a source is a URL (rdt://..., natnet://...) or an ExternalFeed, not {}",
                arg.get_type().name()?
            ))),
        }
    }
}

enum State {
    /// Built, not started.
    Ready(Box<Sampler>),
    /// Started (possibly stopped since: the handle still holds the last rows).
    Started(Arc<SamplerHandle>),
    /// `start()` failed half-way; nothing left to run.
    Failed,
}

/// A fixed-rate sampler fusing the PSoC and optional load cell / mocap
/// streams into rows. Construction opens the port and reads INFO;
/// `start()` vents, starts streaming, captures the atmosphere and starts
/// the thread. Use it as a context manager: leaving stops and vents.
#[pyclass(name = "Sampler", module = "psg._psg_io")]
pub struct PySampler {
    state: Mutex<State>,
    columns: Vec<String>,
    sources: Vec<String>,
    info: Option<Py<PyDict>>,
    rate_hz: f64,
}

impl PySampler {
    /// Wrap parts assembled in Rust (e.g. an emulator in virtual time).
    pub fn from_sampler(py: Python<'_>, sampler: Sampler, rate_hz: f64) -> PyResult<PySampler> {
        let info = match sampler.link() {
            Some(link) => Some(link_info(py, link)?.unbind()),
            None => None,
        };
        Ok(PySampler {
            columns: sampler.columns().to_vec(),
            sources: sampler.source_names().to_vec(),
            info,
            rate_hz,
            state: Mutex::new(State::Ready(Box::new(sampler))),
        })
    }

    fn handle(&self) -> PyResult<Arc<SamplerHandle>> {
        match &*self.lock() {
            State::Started(h) => Ok(h.clone()),
            State::Ready(_) => Err(new_err(
                ErrorKind::Base,
                "the sampler is not started: call start() first",
            )),
            State::Failed => Err(new_err(ErrorKind::Base, "the sampler failed to start")),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn link_info<'py>(py: Python<'py>, link: &PsocLink) -> PyResult<Bound<'py, PyDict>> {
    let d = info_to_dict(py, link.info())?;
    d.set_item("port", link.port())?;
    d.set_item("max_duty", link.max_duty().to_vec())?;
    d.set_item(
        "max_pressure_kpa",
        link.model().calibration().max_pressure_kpa,
    )?;
    d.set_item(
        "calibration_board",
        link.model().calibration().board.clone(),
    )?;
    d.set_item("atmosphere_still_kpa", link.config().atmosphere_still_kpa)?;
    d.set_item(
        "atmosphere_still_s",
        link.config().atmosphere_still.as_secs_f64(),
    )?;
    Ok(d)
}

#[pymethods]
impl PySampler {
    #[new]
    #[pyo3(signature = (port, *, rate_hz = 10.0, calibration = None, max_pressure_kpa = 290.0, loadcell = None, mocap = None, buffer_rows = 100_000, heartbeat = true, realtime_priority = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        port: String,
        rate_hz: f64,
        calibration: Option<String>,
        max_pressure_kpa: f64,
        loadcell: Option<&Bound<'_, PyAny>>,
        mocap: Option<&Bound<'_, PyAny>>,
        buffer_rows: usize,
        heartbeat: bool,
        realtime_priority: Option<i32>,
    ) -> PyResult<PySampler> {
        let psoc = psoc_config(calibration.as_deref().map(Path::new), max_pressure_kpa)?;
        let config = SamplerConfig {
            rate_hz,
            buffer_rows,
            heartbeat,
            realtime_priority,
            ..SamplerConfig::default()
        };
        let specs = [loadcell, mocap]
            .into_iter()
            .flatten()
            .map(SourceSpec::extract)
            .collect::<PyResult<Vec<_>>>()?;
        let sampler = py.detach(|| -> Result<Sampler, PyErr> {
            let link = PsocLink::open(&port, psoc, &MonotonicClock).map_err(|e| psoc_err(&e))?;
            let mut sources: Vec<Box<dyn Source>> = Vec::new();
            for spec in specs {
                sources.push(match spec {
                    SourceSpec::Url(url) => open_source(&url).map_err(|e| source_err(&e))?,
                    SourceSpec::Feed(source) => Box::new(source),
                });
            }
            Sampler::with_parts(Some(link), sources, MonotonicClock::new(), config)
                .map_err(|e| sampler_err(&e))
        })?;
        PySampler::from_sampler(py, sampler, rate_hz)
    }

    /// A sampler on a synthetic in-memory source (no device) and the real
    /// monotonic clock: for benchmarks and self-checks.
    #[staticmethod]
    #[pyo3(signature = (*, rate_hz = 10.0, channels = 8, buffer_rows = 100_000, realtime_priority = None))]
    fn synthetic(
        py: Python<'_>,
        rate_hz: f64,
        channels: usize,
        buffer_rows: usize,
        realtime_priority: Option<i32>,
    ) -> PyResult<PySampler> {
        let config = SamplerConfig {
            rate_hz,
            buffer_rows,
            realtime_priority,
            ..SamplerConfig::default()
        };
        let source: Box<dyn Source> = Box::new(SyntheticSource::new("synthetic", channels));
        let sampler = Sampler::with_parts(None, vec![source], MonotonicClock::new(), config)
            .map_err(|e| sampler_err(&e))?;
        PySampler::from_sampler(py, sampler, rate_hz)
    }

    /// Vent, start the device stream, capture the atmospheric reference and
    /// start the sampler thread.
    fn start(&self, py: Python<'_>) -> PyResult<()> {
        let mut state = self.lock();
        let sampler = match std::mem::replace(&mut *state, State::Failed) {
            State::Ready(s) => s,
            other => {
                *state = other;
                return Err(new_err(ErrorKind::Base, "start() was already called"));
            }
        };
        let handle = py.detach(|| sampler.start()).map_err(|e| sampler_err(&e))?;
        if let (Some(info), Some(atm)) = (&self.info, handle.atmospheric_kpa()) {
            let info = info.bind(py);
            info.set_item("atmospheric_kpa", atm.to_vec())?;
            // How the reference was taken: after how long, from how many still samples
            // (None when the calibration configures it).
            let reference = handle.reference();
            info.set_item("atmosphere_settle_s", reference.map(|r| r.settle_s))?;
            info.set_item("atmosphere_samples", reference.map(|r| r.samples))?;
        }
        *state = State::Started(Arc::new(handle));
        Ok(())
    }

    /// Queue duties (0..1, one per channel) for the next tick. NaN, negative
    /// or > 1 raise SafetyError and nothing is sent; values above the
    /// pressure limit are clamped to it. A vent the board did by itself is
    /// lifted only once `stats()` has reported it (earlier duties are void).
    fn set_duty(&self, duties: Vec<f64>) -> PyResult<()> {
        self.handle()?.set_duty(duties).map_err(|e| sampler_err(&e))
    }

    /// Vent every channel at the next tick and hold them vented: a duty
    /// schedule running on the sampler thread is turned off, and only an
    /// explicit `set_duty` commands duties again.
    fn vent(&self) -> PyResult<()> {
        self.handle()?.vent().map_err(|e| sampler_err(&e))
    }

    /// Tare (bias) the load cell at the next tick: its present load becomes
    /// its zero. Each bias sent counts in ``stats()["sources"][name]["tares"]``.
    fn tare(&self) -> PyResult<()> {
        self.handle()?.tare().map_err(|e| sampler_err(&e))
    }

    /// Every row buffered since the last read, waiting up to `timeout`
    /// seconds for at least one (`None`: until one arrives or the sampler
    /// stops). Returns a dict of numpy arrays; empty arrays on timeout.
    #[pyo3(signature = (timeout = None))]
    fn read<'py>(&self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Bound<'py, PyDict>> {
        if let Some(t) = timeout {
            if t.is_nan() || t < 0.0 {
                return Err(config_error(format!(
                    "timeout = {t} must be >= 0 seconds or None"
                )));
            }
        }
        let handle = self.handle()?;
        let deadline = timeout.map(|t| Instant::now() + Duration::from_secs_f64(t.min(1e9)));
        // Wait in slices so that Ctrl-C reaches Python while we block.
        let slice = Duration::from_millis(100);
        let batch = loop {
            let wait = match deadline {
                Some(d) => d.saturating_duration_since(Instant::now()).min(slice),
                None => slice,
            };
            let batch = py.detach(|| handle.read(Some(wait)));
            let expired = deadline.is_some_and(|d| Instant::now() >= d);
            if !batch.is_empty() || expired || !handle.is_running() {
                break batch;
            }
            py.check_signals()?;
        };
        batch_to_dict(py, batch, self.columns.len(), self.sources.len())
    }

    /// Jitter, overruns, drops, decoder and per-source counters, faults.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let stats = match &*self.lock() {
            State::Started(h) => h.stats(),
            _ => SamplerStats::default(),
        };
        stats_to_dict(py, &stats, 1e3 / self.rate_hz)
    }

    /// Stop the thread (the device is vented and stopped) and join it.
    /// Buffered rows stay readable. Safe to call twice.
    fn stop(&self, py: Python<'_>) {
        let handle = match &*self.lock() {
            State::Started(h) => Some(h.clone()),
            _ => None,
        };
        if let Some(h) = handle {
            py.detach(|| h.stop());
        }
    }

    /// True while the sampler thread runs.
    #[getter]
    fn running(&self) -> bool {
        matches!(&*self.lock(), State::Started(h) if h.is_running())
    }

    /// Column names of `values`, in order (`psoc.pressure0_kpa`, ...).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.columns.clone()
    }

    /// Source names, the order of `ages_ms` columns.
    #[getter]
    fn sources(&self) -> Vec<String> {
        self.sources.clone()
    }

    /// The board's INFO plus the safety limit and calibration board name (and,
    /// after start, the captured atmospheric reference); None without a device.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyDict>> {
        self.info.as_ref().map(|d| d.bind(py).clone())
    }

    fn __enter__(slf: Py<Self>, py: Python<'_>) -> PyResult<Py<Self>> {
        let ready = matches!(&*slf.borrow(py).lock(), State::Ready(_));
        if ready {
            slf.borrow(py).start(py)?;
        }
        Ok(slf)
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, py: Python<'_>, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.stop(py);
        false
    }
}

/// Hand the row buffers to numpy: each Vec becomes an array without a copy.
fn batch_to_dict(
    py: Python<'_>,
    batch: Batch,
    k: usize,
    n_sources: usize,
) -> PyResult<Bound<'_, PyDict>> {
    let n = batch.len();
    let d = PyDict::new(py);
    d.set_item("tick", batch.tick.into_pyarray(py))?;
    d.set_item("host_time_s", batch.host_time_s.into_pyarray(py))?;
    d.set_item("device_time_us", batch.device_time_us.into_pyarray(py))?;
    d.set_item("values", batch.values.into_pyarray(py).reshape([n, k])?)?;
    d.set_item(
        "ages_ms",
        batch.ages_ms.into_pyarray(py).reshape([n, n_sources])?,
    )?;
    d.set_item("flags", batch.flags.into_pyarray(py))?;
    Ok(d)
}

fn stats_to_dict<'py>(
    py: Python<'py>,
    s: &SamplerStats,
    period_ms: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ticks", s.ticks)?;
    d.set_item("overruns", s.overruns)?;
    d.set_item("dropped_rows", s.dropped_rows)?;
    d.set_item("p50_ms", s.p50_ms)?;
    d.set_item("p99_ms", s.p99_ms)?;
    d.set_item("max_ms", s.max_ms)?;
    d.set_item("drift_ms", s.last_lateness_ms)?;
    d.set_item("last_tick", s.last_tick)?;
    d.set_item("period_ms", period_ms)?;
    d.set_item("timer_slack_reduced", s.timer_slack_reduced)?;
    d.set_item("realtime", s.realtime)?;
    d.set_item("running", s.running)?;
    let latch = s.vent_latch.map(|r| match r {
        VentReason::Requested => "requested",
        VentReason::DeviceWatchdog => "watchdog",
        VentReason::DeviceOverpressure => "overpressure",
        VentReason::Reconnected => "reconnected",
    });
    d.set_item("vent_latched", latch)?;
    d.set_item("controller_active", s.controller_active)?;
    d.set_item("device_vents", s.device_vents)?;
    match &s.reference {
        Some(r) => d.set_item("atmosphere", reference_to_dict(py, r)?)?,
        None => d.set_item("atmosphere", py.None())?,
    }
    let (mut crc, mut malformed, mut gaps) = (0, 0, 0);
    let per_source = PyDict::new(py);
    for (name, st) in &s.sources {
        crc += st.crc_errors;
        malformed += st.malformed;
        gaps += st.gaps;
        let sd = PyDict::new(py);
        sd.set_item("packets", st.packets)?;
        sd.set_item("malformed", st.malformed)?;
        sd.set_item("gaps", st.gaps)?;
        sd.set_item("crc_errors", st.crc_errors)?;
        sd.set_item("disconnects", st.disconnects)?;
        sd.set_item("duplicates", st.duplicates)?;
        sd.set_item("reordered", st.reordered)?;
        sd.set_item("tares", st.tares)?;
        per_source.set_item(name, sd)?;
    }
    d.set_item("crc_errors", crc)?;
    d.set_item("malformed", malformed)?;
    d.set_item("seq_gaps", gaps)?;
    d.set_item("sources", per_source)?;
    let faults = PyDict::new(py);
    if let Some(l) = &s.link {
        faults.set_item("watchdog", l.faults_watchdog)?;
        faults.set_item("overpressure", l.faults_overpressure)?;
        faults.set_item("adc", l.faults_adc)?;
        faults.set_item("supply", l.faults_supply)?;
        d.set_item("acks", l.acks)?;
        d.set_item("nacks", l.nacks)?;
        d.set_item("unacked", l.unacked)?;
        d.set_item("clamped", l.clamped)?;
        d.set_item("frames_sent", l.frames_sent)?;
        d.set_item("disconnects", l.disconnects)?;
        d.set_item("reconnects", l.reconnects)?;
        d.set_item("references_taken", l.references_taken)?;
        d.set_item("reference_timeouts", l.reference_timeouts)?;
        d.set_item("board_changes", l.board_changes)?;
    }
    d.set_item("faults", faults)?;
    let events = PyList::empty(py);
    for e in &s.events {
        events.append(event_to_dict(py, e)?)?;
    }
    d.set_item("events", events)?;
    d.set_item("errors", s.errors.clone())?;
    Ok(d)
}

fn event_to_dict<'py>(py: Python<'py>, e: &LinkEvent) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match e {
        LinkEvent::Fault {
            host_ns,
            code,
            channel,
            detail,
        } => {
            d.set_item("kind", "fault")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
            d.set_item("code", format!("{code:?}"))?;
            d.set_item("channel", *channel)?;
            d.set_item("detail", *detail)?;
        }
        LinkEvent::Nack {
            host_ns,
            msg_type,
            code,
        } => {
            d.set_item("kind", "nack")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
            d.set_item("msg_type", *msg_type)?;
            d.set_item("code", format!("{code:?}"))?;
        }
        LinkEvent::Disconnected { host_ns } => {
            d.set_item("kind", "disconnected")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
        }
        LinkEvent::Reconnected { host_ns } => {
            d.set_item("kind", "reconnected")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
        }
        LinkEvent::ReferenceTaken { host_ns, reference } => {
            d.set_item("kind", "reference_taken")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
            d.set_item("atmosphere", reference_to_dict(py, reference)?)?;
        }
        LinkEvent::ReferenceNotSettled {
            host_ns,
            last_change_kpa,
        } => {
            d.set_item("kind", "reference_not_settled")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
            d.set_item("last_change_kpa", *last_change_kpa)?;
        }
        LinkEvent::BoardChanged { host_ns, detail } => {
            d.set_item("kind", "board_changed")?;
            d.set_item("host_time_s", *host_ns as f64 / 1e9)?;
            d.set_item("detail", detail.clone())?;
        }
    }
    Ok(d)
}

fn reference_to_dict<'py>(
    py: Python<'py>,
    r: &AtmosphericReference,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("atmospheric_kpa", r.atmospheric_kpa.clone())?;
    d.set_item("settle_s", r.settle_s)?;
    d.set_item("samples", r.samples)?;
    d.set_item("host_time_s", r.taken_ns as f64 / 1e9)?;
    d.set_item("index", r.index)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySampler>()?;
    Ok(())
}
